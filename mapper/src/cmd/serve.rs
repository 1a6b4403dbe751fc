//! `navone-mapper serve`: the mapper node. With `--scene DIR` (the paper's "map, then
//! navigate") it publishes a pre-built scene folder and again whenever the folder's files
//! change on disk (a map update); with `--frames` it integrates the camera channel's posed
//! frames as they arrive (in a worker, so the heartbeat never waits for a snapshot) and
//! publishes the map as it grows (and with `--save DIR` writes it there as a scene folder).

use anyhow::{Context, Result};
use navone_ipc::messages::{map_payload_len, read_frame_payload, CameraFrame, NodeState};
use navone_ipc::{
    spawn_worker, MapSender, Next, NodeHarness, NodeRole, Offer, Queue, Worker, WorkerContext,
};
use navone_mapper::depth::live::{LiveMultiview, LIVE_FOOT_RANGE_M};
use navone_mapper::depth::DepthSource;
use navone_mapper::output::write_scene;
use navone_mapper::segment::{RenderedLabels, Segmenter};
use navone_mapper::{LabelSet, Mapper, MapperConfig};
use navone_runtime::body::BodyArgs;
use navone_runtime::exit::misconfigured;
use navone_runtime::TopDownMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant, SystemTime};

#[derive(clap::Args)]
pub struct ServeArgs {
    /// Scene folder to publish (rgb.png, sem.png, occ.png, map.ron).
    #[arg(long, required_unless_present = "frames", conflicts_with = "frames")]
    scene: Option<PathBuf>,
    /// How often the folder is checked for changes, s.
    #[arg(long, default_value_t = 1.0)]
    watch: f64,
    /// Live mode: integrate posed camera frames from the loop's camera channel.
    #[arg(long)]
    frames: bool,
    /// Mapper settings for the live mode (RON).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Live mode: the floor under each camera pose is marked free out to the body's radius.
    #[command(flatten)]
    body: BodyArgs,
    /// Smallest time between two published maps in the live mode, s.
    #[arg(long, default_value_t = 1.0)]
    publish_period: f64,
    /// Live mode: also write every published map to this folder (the scene files and the
    /// ROS map_server pair, each file atomically), and the last one as the node stops.
    #[arg(long, requires = "frames")]
    save: Option<PathBuf>,
    /// Live mode: depth from the frames' depth images, or from the posed RGB images and
    /// their labels alone (the floor plane, the feet of what stands on it, plane-sweep
    /// stereo on key frames).
    #[arg(long, value_enum, default_value = "sensor", requires = "frames")]
    depth: DepthSource,
    /// With `--depth multiview`: the floor's height in the camera poses' world frame, m (a
    /// ground robot's odometry frame lies on the floor).
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    floor_y: f64,
    /// With `--depth multiview`: the farthest an obstacle's foot is marked, m (its place
    /// along the ray grows uncertain with the square of the distance).
    #[arg(long, default_value_t = LIVE_FOOT_RANGE_M)]
    foot_range: f64,
    /// With `--depth multiview`: plane-sweep stereo on key frames for what is not floor
    /// (`--stereo false`: the floor and the feet of what stands on it only).
    #[arg(long, default_value_t = true, action = clap::ArgAction::Set)]
    stereo: bool,
}

pub fn run(a: ServeArgs) -> Result<()> {
    if let Some(scene) = &a.scene {
        return serve_scene(scene, a.watch);
    }
    let mut config = match &a.config {
        Some(p) => MapperConfig::load(p).map_err(misconfigured)?,
        None => MapperConfig::default(),
    };
    config.footprint_radius_m = a.body.load().map_err(misconfigured)?.radius_m;
    let fusion = match a.depth {
        DepthSource::Sensor => Fusion::Sensor,
        // Live, multiview is always frame by frame.
        DepthSource::Multiview | DepthSource::Live => {
            if !a.floor_y.is_finite() {
                return Err(misconfigured(format!(
                    "--floor-y {}: expected metres",
                    a.floor_y
                )));
            }
            if !(a.foot_range.is_finite() && a.foot_range > 0.0) {
                return Err(misconfigured(format!(
                    "--foot-range {}: expected a positive number of metres",
                    a.foot_range
                )));
            }
            // As offline: matched voxels seen once are left out of the projection, but in
            // cells where no frame saw floor (the tops of things).
            let stereo = config.stereo.clone();
            config.min_voxel_points = config.min_voxel_points.max(stereo.min_voxel_points);
            config.min_points_unseen_floor = stereo.live_min_points_unseen_floor;
            Fusion::Multiview(Box::new(LiveMultiview::with_plane_sweep(
                stereo,
                a.floor_y,
                a.foot_range,
                a.stereo,
            )))
        }
    };
    config.validate().map_err(misconfigured)?;
    serve_frames(config, fusion, a.publish_period, a.save)
}

/// Where the fused depth comes from in the live mode.
enum Fusion {
    Sensor,
    Multiview(Box<LiveMultiview>),
}

impl Fusion {
    /// Labels `frame` (the rendered labels stand in for a segmenter) where the mapper uses
    /// labels, and fuses it.
    fn fuse(&mut self, mapper: &mut Mapper, frame: CameraFrame) -> Result<()> {
        let CameraFrame {
            camera, mut frame, ..
        } = frame;
        if mapper.config().labels != LabelSet::None || matches!(self, Fusion::Multiview(_)) {
            RenderedLabels.segment(&mut frame)?;
        }
        match self {
            Fusion::Sensor => {
                mapper.integrate(&frame.view(&camera))?;
            }
            Fusion::Multiview(live) => live.integrate(mapper, frame, &camera)?,
        }
        Ok(())
    }

    fn describe(&self) -> String {
        match self {
            Fusion::Sensor => "sensor depth".into(),
            Fusion::Multiview(live) => {
                let error = live
                    .median_abs_error_m()
                    .map_or("–".into(), |e| format!("{e:.3} m"));
                let s = live.stats();
                format!(
                    "multiview: {} frames, {} key frames ({} with stereo, {} stereo pixels in \
                     {:.1} s, median error {error}), {} floor pixels, {} obstacle feet",
                    s.frames,
                    s.key_frames,
                    s.stereo_key_frames,
                    s.stereo_pixels,
                    s.estimate_seconds,
                    s.floor_pixels,
                    s.obstacle_feet
                )
            }
        }
    }
}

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

fn serve_scene(scene: &Path, watch: f64) -> Result<()> {
    let map = TopDownMap::load(scene).map_err(misconfigured)?;
    let node = NodeHarness::new(NodeRole::MAPPER)?;
    let bytes = map_payload_len(map.width(), map.height()).context("map too large to send")?;
    let tx = node.keep_latest(node.bus().map_sender(&node.names().map(), bytes)?);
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
    node.set_state(NodeState::READY);
    let check = node.every(Duration::from_secs_f64(watch.max(0.05)))?;
    node.run(|wake| -> Result<()> {
        let changed = wake
            .fired(&check)
            .then(|| stamp(scene))
            .filter(|s| *s != last_stamp);
        if let Some(now) = changed {
            match TopDownMap::load(scene) {
                Ok(m) => {
                    last_stamp = now;
                    seq += 1;
                    match tx.send(&m, seq) {
                        Ok(()) => tracing::info!("mapper: map {seq} published (changed on disk)"),
                        Err(e) => tracing::warn!("mapper: map {seq} not sent: {e}"),
                    }
                }
                // A half-written folder: keep the last good map and look again.
                Err(e) => tracing::warn!("mapper: {e}; keeping map {seq}"),
            }
        }
        Ok(())
    })?;
    Ok(())
}

/// Frames that may wait for the mapping worker; more are dropped (and counted).
const QUEUE: usize = 8;

fn serve_frames(
    config: MapperConfig,
    fusion: Fusion,
    publish_period: f64,
    save: Option<PathBuf>,
) -> Result<()> {
    let mapper = Mapper::new(config)?;
    let node = NodeHarness::new(NodeRole::MAPPER)?;
    let camera = node.bus().frame_receiver(&node.names().camera())?;
    let period = Duration::from_secs_f64(publish_period.max(0.05));
    let worker: Worker<CameraFrame> =
        spawn_worker(&node, "worker", Queue::Bounded(QUEUE), move |ctx| {
            integrate(ctx, mapper, fusion, period, save.as_deref())
        })?;
    node.set_state(NodeState::READY);
    tracing::info!("mapper: live mode, namespace {}", node.names().namespace());
    let _frames = node.wake_on(&camera)?;
    node.run(|_| -> Result<()> {
        // Every wake-up looks at the channel (samples can come without an event).
        camera.for_each(|h, payload| {
            let Some(f) = node.valid(camera.name(), read_frame_payload(h, payload)) else {
                return;
            };
            if worker.offer(f) == Offer::Full {
                let dropped = node.count_dropped();
                if dropped.is_power_of_two() {
                    tracing::warn!("mapper: {dropped} frames dropped (integration behind)");
                }
            }
        })?;
        Ok(())
    })?;
    Ok(())
}

/// The mapping worker: integrates frames as they come and publishes the map when it has
/// changed, at most once per `period` (and once more as it stops), writing it to `save`.
fn integrate(
    ctx: WorkerContext<CameraFrame>,
    mut mapper: Mapper,
    mut fusion: Fusion,
    period: Duration,
    save: Option<&Path>,
) -> Result<()> {
    let bytes = map_payload_len(512, 512).expect("a map within the limits");
    let map_tx = ctx.keep_latest(ctx.bus.map_sender(&ctx.names.map(), bytes)?);
    ctx.ready();
    let (mut seq, mut pending, mut last) = (0u64, false, Instant::now());
    loop {
        match ctx.next_within(period.saturating_sub(last.elapsed())) {
            Next::Job(frame) => {
                let seq = frame.seq;
                match fusion.fuse(&mut mapper, frame) {
                    Ok(()) => pending = true,
                    Err(e) => tracing::warn!("mapper: frame {seq} dropped: {e:#}"),
                }
            }
            Next::Timeout => {}
            Next::Closed => {
                if pending && publish(&mapper, &map_tx, seq + 1, save) {
                    seq += 1;
                }
                break;
            }
        }
        if pending && last.elapsed() >= period {
            last = Instant::now();
            pending = !publish(&mapper, &map_tx, seq + 1, save);
            seq += u64::from(!pending);
        }
    }
    tracing::info!("mapper: stopped after {seq} maps; {}", fusion.describe());
    Ok(())
}

/// Projects the map and sends it as map `seq` (and writes it to `save`); whether there was
/// one to send.
fn publish(mapper: &Mapper, tx: &MapSender, seq: u64, save: Option<&Path>) -> bool {
    match mapper.snapshot() {
        Ok(s) => {
            let m = &s.map;
            if let Some(dir) = save {
                if let Err(e) = write_scene(m, dir) {
                    tracing::warn!("mapper: map {seq} not saved to {}: {e}", dir.display());
                }
            }
            match tx.send(m, seq) {
                Ok(()) => tracing::info!(
                    "mapper: map {seq} ({}×{}) from {} frames, {} voxels",
                    m.width(),
                    m.height(),
                    mapper.frames(),
                    mapper.voxels().len()
                ),
                Err(e) => tracing::warn!("mapper: map {seq} not sent: {e}"),
            }
            true
        }
        // Too little seen yet (no floor in view): wait for more frames.
        Err(e) => {
            tracing::debug!("mapper: no map yet: {e}");
            false
        }
    }
}
