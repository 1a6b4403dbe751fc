//! The simulated robot's camera as part of the sim node: a worker thread with its own
//! iceoryx2 node renders the house from the robot's true pose (the newest one handed over;
//! older ones are dropped while it renders) and publishes posed RGB-D + label frames on the
//! loop's camera channel for the mapper.

use crate::house::House;
use crate::render::camera::{render, CameraRig, View};
use crate::render::solid::Solid;
use crate::render::CEILING_M;
use anyhow::{Context, Result};
use crossbeam_channel::{bounded, Receiver, Sender, TrySendError};
use navone_runtime::ipc::messages::{frame_payload_len, now_s};
use navone_runtime::ipc::{Bus, Names};
use navone_runtime::rgbd::FrameView;
use navone_runtime::TopDownMap;
use std::path::Path;
use std::thread::JoinHandle;

/// Hands robot poses `(x, z, yaw)` to the camera thread.
pub struct CameraNode {
    poses: Option<Sender<(f64, f64, f64)>>,
    worker: Option<JoinHandle<Result<u64>>>,
}

impl CameraNode {
    /// Loads the house's geometry (`layout.ron` in `scene_dir`) and starts the worker.
    pub fn start(
        scene_dir: &Path,
        map: &TopDownMap,
        rig: CameraRig,
        names: &Names,
    ) -> Result<Self> {
        let house = House::load_layout(scene_dir).with_context(|| {
            format!(
                "the camera needs {}/layout.ron (a generated house)",
                scene_dir.display()
            )
        })?;
        let solid = Solid::new(map.clone(), &house, CEILING_M);
        let (tx, rx) = bounded(1);
        let names = names.clone();
        let worker = std::thread::Builder::new()
            .name("sim-camera".into())
            .spawn(move || run(solid, rig, &names, rx))
            .context("starting the camera thread")?;
        Ok(Self {
            poses: Some(tx),
            worker: Some(worker),
        })
    }

    /// Offers the robot's current pose; dropped when the camera is still busy.
    pub fn offer(&self, pose: (f64, f64, f64)) {
        if let Some(tx) = &self.poses {
            match tx.try_send(pose) {
                Ok(()) | Err(TrySendError::Full(_)) => {}
                Err(TrySendError::Disconnected(_)) => {
                    tracing::warn!("sim: the camera thread has stopped")
                }
            }
        }
    }
}

impl Drop for CameraNode {
    fn drop(&mut self) {
        self.poses = None;
        if let Some(w) = self.worker.take() {
            match w.join() {
                Ok(Ok(n)) => tracing::info!("sim: camera published {n} frames"),
                Ok(Err(e)) => tracing::warn!("sim: camera: {e:#}"),
                Err(_) => tracing::warn!("sim: the camera thread panicked"),
            }
        }
    }
}

fn run(
    solid: Solid,
    rig: CameraRig,
    names: &Names,
    poses: Receiver<(f64, f64, f64)>,
) -> Result<u64> {
    let bus = Bus::new(&format!("{}_sim_camera", names.namespace()))?;
    let cam = rig.intrinsics;
    let tx = bus.frame_sender(
        &names.camera(),
        frame_payload_len(cam.width, cam.height, true),
    )?;
    let mut view = View::new(&cam);
    let mut seq = 0;
    while let Ok((x, z, yaw)) = poses.recv() {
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
    Ok(seq)
}
