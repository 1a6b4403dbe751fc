//! `navone-mapper serve`: the mapper node. With `--scene DIR` (the paper's "map, then
//! navigate") it publishes a pre-built scene folder and again whenever the folder's files
//! change on disk (a map update); with `--frames` it integrates the camera channel's posed
//! frames as they arrive and publishes the map as it grows.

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

/// Options of the live mode.
pub struct LiveOptions {
    pub config: navone_mapper::MapperConfig,
    /// Smallest time between two published maps, s.
    pub publish_period: f64,
}

/// Frames handed from the event loop to the mapping worker.
const QUEUE: usize = 8;

/// The live mode: integrates the camera channel's frames as they arrive (in a worker
/// thread, so the heartbeat never waits for a snapshot) and publishes the map when it has
/// changed, at most once per `publish_period`.
pub fn serve_frames(opts: LiveOptions) -> Result<()> {
    use crossbeam_channel::{bounded, RecvTimeoutError, TrySendError};
    use navone_mapper::Mapper;
    use navone_runtime::ipc::messages::read_frame_payload;
    use navone_runtime::ipc::Bus;

    let mut node = NodeHarness::new("mapper")?;
    let names = node.names.clone();
    let camera_rx = node.bus.frame_receiver(&names.camera())?;
    let (tx, rx) = bounded::<navone_runtime::ipc::messages::CameraFrame>(QUEUE);
    let mut mapper = Mapper::new(opts.config)?;
    let worker_names = names.clone();
    let period = Duration::from_secs_f64(opts.publish_period.max(0.05));
    let worker = std::thread::Builder::new()
        .name("mapper-worker".into())
        .spawn(move || -> Result<u64> {
            let bus = Bus::new(&format!("{}_mapper_worker", worker_names.namespace()))?;
            let map_tx = bus.map_sender(&worker_names.map(), map_payload_len(512, 512))?;
            let mut seq = 0u64;
            let mut pending = false;
            let mut last = std::time::Instant::now();
            loop {
                let wait = period.saturating_sub(last.elapsed());
                match rx.recv_timeout(wait) {
                    Ok(frame) => {
                        if let Err(e) = mapper.integrate(&frame.view()) {
                            tracing::warn!("mapper: frame {} dropped: {e}", frame.seq);
                            continue;
                        }
                        pending = true;
                    }
                    Err(RecvTimeoutError::Timeout) => {}
                    Err(RecvTimeoutError::Disconnected) => return Ok(seq),
                }
                if pending && last.elapsed() >= period {
                    last = std::time::Instant::now();
                    match mapper.snapshot() {
                        Ok(s) => {
                            seq += 1;
                            let m = &s.projection.map;
                            match map_tx.send(m, seq) {
                                Ok(()) => tracing::info!(
                                    "mapper: map {seq} ({}×{}) from {} frames, {} voxels",
                                    m.width(),
                                    m.height(),
                                    mapper.frames(),
                                    mapper.voxels().len()
                                ),
                                Err(e) => tracing::warn!("mapper: map {seq} not sent: {e}"),
                            }
                            pending = false;
                        }
                        // Too little seen yet (no floor in view): wait for more frames.
                        Err(e) => tracing::debug!("mapper: no map yet: {e}"),
                    }
                }
            }
        })
        .context("starting the mapping worker")?;
    node.set_state(node_state::READY);
    tracing::info!("mapper: live mode, namespace {}", names.namespace());
    let waitset = node.waitset()?;
    let beat = waitset
        .attach_interval(HEARTBEAT_PERIOD)
        .context("heartbeat")?;
    let _frames = waitset
        .attach_notification(camera_rx.listener())
        .context("camera listener")?;
    let mut dropped = 0u64;
    let result = waitset.wait_and_process(|id| {
        if id.has_event_from(&beat) {
            node.beat();
        }
        // Every wake-up looks at the channel (samples can come without an event).
        let r = camera_rx.for_each(|h, payload| match read_frame_payload(h, payload) {
            Ok(f) => match tx.try_send(f) {
                Ok(()) => {}
                Err(TrySendError::Full(_)) => {
                    dropped += 1;
                    if dropped.is_power_of_two() {
                        tracing::warn!("mapper: {dropped} frames dropped (integration behind)");
                    }
                }
                Err(TrySendError::Disconnected(_)) => {}
            },
            Err(e) => tracing::warn!("mapper: bad camera frame {}: {e}", h.seq),
        });
        if let Err(e) = r {
            tracing::warn!("mapper: camera channel: {e}");
        }
        CallbackProgression::Continue
    });
    drop(tx);
    match worker.join() {
        Ok(Ok(n)) => tracing::info!("mapper: stopped after {n} maps"),
        Ok(Err(e)) => tracing::warn!("mapper: worker: {e:#}"),
        Err(_) => tracing::warn!("mapper: the worker panicked"),
    }
    result.map_err(|e| anyhow::anyhow!("mapper event loop: {e:?}"))?;
    Ok(())
}
