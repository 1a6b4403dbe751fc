//! The replay mode: the poses of a TUM trajectory or of a recording (a bag folder or an MCAP
//! file, [`read_poses`]) go out
//! with their original timing; the node stops when the last one is out.

use anyhow::Result;
use navone_ipc::messages::{now_ns, NodeState, PoseMsg};
use navone_ipc::{NodeHarness, NodeRole};
use navone_recording::read_poses;
use navone_rgbd::tum::read_trajectory;
use navone_runtime::exit::misconfigured;
use std::path::Path;
use std::time::{Duration, Instant};

pub fn serve(path: &Path, rate: f64) -> Result<()> {
    let recording = path.is_dir() || path.extension().is_some_and(|e| e == "mcap");
    let poses = if recording {
        read_poses(path).map_err(misconfigured)?
    } else {
        read_trajectory(path).map_err(misconfigured)?
    };
    tracing::info!(
        "sim: replaying {} poses from {}",
        poses.len(),
        path.display()
    );
    let node = NodeHarness::new(NodeRole::SIM)?;
    let pose_tx = node.bus().sender(&node.names().pose())?;
    let tick = node.every(Duration::from_secs_f64(1.0 / rate))?;
    let (t0, started) = (poses[0].t, Instant::now());
    let (mut next, mut seq) = (0usize, 0u64);
    node.set_state(NodeState::READY);
    node.run(|wake| -> Result<()> {
        if !wake.fired(&tick) {
            return Ok(());
        }
        let elapsed = started.elapsed().as_secs_f64();
        let mut due = None;
        while next < poses.len() && poses[next].t - t0 <= elapsed {
            due = Some(poses[next].pose);
            next += 1;
        }
        if let Some(p) = due {
            seq += 1;
            let _ = pose_tx.send(PoseMsg::new(&p, seq, now_ns()));
        }
        if next == poses.len() {
            tracing::info!("sim: replay finished");
            node.stop();
        }
        Ok(())
    })?;
    Ok(())
}
