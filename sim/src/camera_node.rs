//! The simulated robot's camera, a worker of the sim node: it renders the house from the
//! robot's true pose (the newest one offered; others are dropped while it renders) and
//! publishes posed RGB-D + label frames on the loop's camera channel for the mapper.

use crate::house::House;
use crate::render::camera::{render, CameraRig, View};
use crate::render::solid::Solid;
use crate::render::CEILING_M;
use anyhow::{Context, Result};
use navone_ipc::messages::{frame_payload_len, now_s};
use navone_ipc::{spawn_worker, NodeHarness, Queue, Worker, WorkerContext};
use navone_rgbd::FrameView;
use navone_runtime::TopDownMap;
use std::path::Path;

/// A robot pose `(x, z, yaw)` to render from.
pub type ViewPose = (f64, f64, f64);

/// Loads the house's geometry (`layout.ron` in `scene_dir`) and starts the camera worker;
/// offer it poses with [`Worker::offer`].
pub fn start(
    node: &NodeHarness,
    scene_dir: &Path,
    map: &TopDownMap,
    rig: CameraRig,
) -> Result<Worker<ViewPose>> {
    let house = House::load_layout(scene_dir).with_context(|| {
        format!(
            "the camera needs {}/layout.ron (a generated house)",
            scene_dir.display()
        )
    })?;
    let solid = Solid::new(map.clone(), &house, CEILING_M);
    Ok(spawn_worker(
        node,
        "camera",
        Queue::Bounded(1),
        move |ctx| run(ctx, solid, rig),
    )?)
}

fn run(ctx: WorkerContext<ViewPose>, solid: Solid, rig: CameraRig) -> Result<()> {
    let cam = rig.intrinsics;
    let bytes = frame_payload_len(cam.width, cam.height, true)
        .with_context(|| format!("a {}×{} camera is too large", cam.width, cam.height))?;
    let tx = ctx.bus.frame_sender(&ctx.names.camera(), bytes)?;
    ctx.ready();
    let mut view = View::new(&cam);
    let mut seq = 0;
    while let Some((x, z, yaw)) = ctx.next() {
        let pose = rig.pose(x, z, yaw);
        render(&solid, &rig, &pose, &mut view);
        seq += 1;
        let frame = FrameView {
            t: now_s(),
            camera: &cam,
            pose: &pose,
            rgb: &view.rgb,
            depth: &view.depth,
            labels: Some(&view.labels),
        };
        if let Err(e) = tx.send_frame(&frame, seq) {
            tracing::warn!("sim: camera frame {seq} not sent: {e}");
        }
    }
    tracing::info!("sim: camera published {seq} frames");
    Ok(())
}
