//! `navone-mapper serve --scene DIR`: the mapper node of the paper's "map, then navigate"
//! mode. It publishes a pre-built scene folder and publishes it again whenever the folder's
//! `map.ron` or layers change on disk (a map update).

use anyhow::{Context, Result};
use navone_runtime::ipc::iceoryx2::prelude::*;
use navone_runtime::ipc::messages::{map_payload_len, node_state};
use navone_runtime::ipc::{NodeHarness, HEARTBEAT_PERIOD};
use navone_runtime::TopDownMap;
use std::path::Path;
use std::time::{Duration, SystemTime};

/// The newest modification time of the scene's files.
fn stamp(dir: &Path) -> Option<SystemTime> {
    ["map.ron", "rgb.png", "sem.png", "occ.png"]
        .iter()
        .filter_map(|f| {
            std::fs::metadata(dir.join(f))
                .and_then(|m| m.modified())
                .ok()
        })
        .max()
}

pub fn serve(scene: &Path, watch: f64) -> Result<()> {
    let map = TopDownMap::load(scene)?;
    let mut node = NodeHarness::new("mapper")?;
    let names = node.names.clone();
    let tx = node
        .bus
        .map_sender(&names.map(), map_payload_len(map.width(), map.height()))?;
    let mut seq = 1u64;
    tx.send(&map, seq)?;
    let mut last_stamp = stamp(scene);
    tracing::info!(
        "mapper: published {} ({}×{}, {} m/px)",
        scene.display(),
        map.width(),
        map.height(),
        map.meta.meters_per_pixel
    );
    node.set_state(node_state::READY);
    let waitset = node.waitset()?;
    let beat = waitset
        .attach_interval(HEARTBEAT_PERIOD)
        .context("heartbeat")?;
    let check = waitset
        .attach_interval(Duration::from_secs_f64(watch.max(0.05)))
        .context("watch interval")?;
    waitset
        .wait_and_process(|id| {
            if id.has_event_from(&beat) {
                node.beat();
                // Hands the current map to subscribers that connected since.
                tx.update_connections();
            }
            if id.has_event_from(&check) {
                let now = stamp(scene);
                if now != last_stamp {
                    match TopDownMap::load(scene) {
                        Ok(m) => {
                            last_stamp = now;
                            seq += 1;
                            match tx.send(&m, seq) {
                                Ok(()) => {
                                    tracing::info!("mapper: map {seq} published (changed on disk)")
                                }
                                Err(e) => tracing::warn!("mapper: map {seq} not sent: {e}"),
                            }
                        }
                        // A half-written folder: keep the last good map and look again.
                        Err(e) => tracing::warn!("mapper: {e}; keeping map {seq}"),
                    }
                }
            }
            CallbackProgression::Continue
        })
        .map_err(|e| anyhow::anyhow!("mapper event loop: {e:?}"))?;
    Ok(())
}
