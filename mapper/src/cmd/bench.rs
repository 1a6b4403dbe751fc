//! `navone-mapper bench`: the voxel grid against the plain alternative — one hash map keyed
//! by the full voxel index — side by side in one run. Part 1 fills both with a synthetic
//! 30 m × 30 m floor with walls every 4 m (1 cm voxels, walls up to the height filter) and
//! reports memory; part 2 integrates rendered 640×480 frames and reports frames per second
//! (median over rounds), with the back-projection and the insertion timed separately and a
//! memory-bandwidth floor for comparison.

use anyhow::{ensure, Result};
use navone_mapper::mapper::Observation;
use navone_mapper::voxels::{Voxel, VoxelGrid};
use navone_mapper::{Mapper, MapperConfig};
use navone_rgbd::{Association, FrameView, RgbdFrame, Sequence};
use navone_runtime::memory::{peak_rss_mib, reset_peak_rss, rss_mib};
use rustc_hash::FxHashMap;
use std::hint::black_box;
use std::path::PathBuf;
use std::time::Instant;

#[derive(clap::Args)]
pub struct BenchArgs {
    /// A rendered sequence (`navone-sim render`) whose frames are integrated.
    #[arg(long)]
    seq: PathBuf,
    /// Frames integrated per round.
    #[arg(long, default_value_t = 60)]
    frames: usize,
    /// Rounds of integration; the median round is reported.
    #[arg(long, default_value_t = 5)]
    rounds: usize,
    /// Side of the square floor of the memory part, m.
    #[arg(long, default_value_t = 30.0)]
    floor_m: f64,
}

/// The plain alternative: one table for the whole map.
#[derive(Default)]
struct PlainGrid(FxHashMap<[i64; 3], Voxel>);

impl PlainGrid {
    fn add_batch(&mut self, obs: &[Observation]) {
        for &(i, rgb, label) in obs {
            self.0
                .entry(i)
                .and_modify(|v| v.add(rgb, label))
                .or_insert_with(|| Voxel::new(rgb, label));
        }
    }

    fn heap_bytes(&self) -> usize {
        self.0.capacity() * (std::mem::size_of::<([i64; 3], Voxel)>() + 1)
    }
}

/// The synthetic floor, one z-row of 1 cm at a time: floor voxels plus both faces of the
/// walls every 4 m, up to 2.25 m.
fn floor_rows(side_m: f64, mut f: impl FnMut(&[Observation])) -> usize {
    let n = (side_m / 0.01) as i64;
    let wall_every = 400;
    let wall_top = 225;
    let mut row = Vec::new();
    let mut total = 0;
    let grey = [128, 128, 128];
    for z in 0..n {
        row.clear();
        let z_wall = z % wall_every == 0 || z % wall_every == 1;
        for x in 0..n {
            row.push(([x, 0, z], grey, 2));
            let x_wall = x % wall_every == 0 || x % wall_every == 1;
            if x_wall || z_wall {
                for y in 1..wall_top {
                    row.push(([x, y, z], grey, 1));
                }
            }
        }
        total += row.len();
        f(&row);
    }
    total
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Copy bandwidth of this machine, GB/s (a 256 MiB buffer, best of 3).
fn copy_bandwidth() -> f64 {
    let src = vec![1u8; 256 << 20];
    let mut dst = vec![0u8; 256 << 20];
    (0..3)
        .map(|_| {
            let t = Instant::now();
            dst.copy_from_slice(&src);
            black_box(&dst);
            2.0 * src.len() as f64 / t.elapsed().as_secs_f64() / 1e9
        })
        .fold(0.0, f64::max)
}

pub fn run(a: BenchArgs) -> Result<()> {
    ensure!(
        a.frames > 0 && a.rounds > 0,
        "--frames and --rounds must be positive"
    );
    memory(a.floor_m);
    println!("part 2: integrating frames of {}", a.seq.display());
    let seq = Sequence::open(&a.seq, Association::default())?;
    integration(&seq, a.frames, a.rounds)?;
    stereo(&seq, a.rounds)
}

/// Time and peak memory of filling a structure with the synthetic floor.
fn fill(side_m: f64, mut add: impl FnMut(&[Observation])) -> (usize, f64, f64) {
    let base = rss_mib().unwrap_or(0.0);
    reset_peak_rss();
    let t = Instant::now();
    let obs = floor_rows(side_m, |row| add(row));
    (
        obs,
        t.elapsed().as_secs_f64(),
        peak_rss_mib().unwrap_or(0.0) - base,
    )
}

/// Part 1: the synthetic floor into the chunked grid and into one hash map.
fn memory(floor_m: f64) {
    println!("part 1: a {0} m × {0} m floor at 1 cm", floor_m);
    let resettable = reset_peak_rss();
    let mut chunked = VoxelGrid::default();
    let (obs, chunked_s, chunked_peak) = fill(floor_m, |row| chunked.add_batch(row));
    let (chunked_heap, voxels) = (chunked.heap_bytes(), chunked.len());
    drop(chunked);
    let mut plain = PlainGrid::default();
    let (_, plain_s, plain_peak) = fill(floor_m, |row| plain.add_batch(row));
    let plain_heap = plain.heap_bytes();
    drop(plain);
    let mib = |b: usize| b as f64 / (1u64 << 20) as f64;
    println!("  {obs} observations, {voxels} voxels");
    println!(
        "  {:<28} {:>10} {:>14} {:>10}",
        "", "table MiB", "peak RSS MiB", "seconds"
    );
    for (name, heap, peak, secs) in [
        (
            "chunked (this mapper)",
            chunked_heap,
            chunked_peak,
            chunked_s,
        ),
        (
            "one FxHashMap<[i64; 3], _>",
            plain_heap,
            plain_peak,
            plain_s,
        ),
    ] {
        println!("  {name:<28} {:>10.0} {peak:>14.0} {secs:>10.2}", mib(heap));
    }
    println!(
        "  plain / chunked: memory {:.2}×, time {:.2}×{}",
        plain_peak / chunked_peak.max(1e-9),
        plain_s / chunked_s,
        if resettable {
            ""
        } else {
            " (peak RSS could not be reset: figures are cumulative)"
        }
    );
}

/// Seconds per frame of one round: the whole integration, the back-projection alone, and
/// the insertion of the same observations into each structure.
struct Round {
    full: f64,
    observe: f64,
    chunked: f64,
    plain: f64,
    observations: usize,
}

fn round(refs: &[FrameView]) -> Result<Round> {
    let n = refs.len() as f64;
    let mut mapper = Mapper::new(MapperConfig::default())?;
    let t = Instant::now();
    for f in refs {
        mapper.integrate(f)?;
    }
    let full = t.elapsed().as_secs_f64() / n;
    // The same observations, into each structure on its own.
    let mut probe = Mapper::new(MapperConfig::default())?;
    let mut all: Vec<Vec<Observation>> = Vec::with_capacity(refs.len());
    let t = Instant::now();
    for f in refs {
        all.push(probe.observe(f)?.to_vec());
    }
    let observe = t.elapsed().as_secs_f64() / n;
    let mut g = VoxelGrid::default();
    let t = Instant::now();
    for o in &all {
        g.add_batch(o);
    }
    let chunked = t.elapsed().as_secs_f64() / n;
    let mut p = PlainGrid::default();
    let t = Instant::now();
    for o in &all {
        p.add_batch(o);
    }
    let plain = t.elapsed().as_secs_f64() / n;
    black_box((g.len(), p.0.len()));
    let observations = all.iter().map(Vec::len).sum::<usize>() / refs.len();
    Ok(Round {
        full,
        observe,
        chunked,
        plain,
        observations,
    })
}

/// Part 2: integrating rendered frames, with the memory-bandwidth floor beside it.
fn integration(seq: &Sequence, frames: usize, rounds: usize) -> Result<()> {
    let n = frames.min(seq.frames.len());
    let loaded: Vec<RgbdFrame> = (0..n).map(|i| seq.load(i)).collect::<Result<_, _>>()?;
    let refs: Vec<FrameView> = loaded.iter().map(|f| f.view(&seq.camera)).collect();
    let runs = (0..rounds)
        .map(|_| round(&refs))
        .collect::<Result<Vec<_>>>()?;
    let med = |f: fn(&Round) -> f64| median(&mut runs.iter().map(f).collect::<Vec<_>>());
    let (full, observe) = (med(|r| r.full), med(|r| r.observe));
    let (ic, ip) = (med(|r| r.chunked), med(|r| r.plain));
    let cam = seq.camera;
    println!(
        "  {n} frames of {}×{}, {} observations per frame, {rounds} rounds (medians)",
        cam.width,
        cam.height,
        runs.last().map_or(0, |r| r.observations)
    );
    println!(
        "  integrate (this mapper): {:.2} ms/frame = {:.1} frames/s",
        full * 1e3,
        1.0 / full
    );
    println!(
        "    back-projection and filters: {:.2} ms/frame",
        observe * 1e3
    );
    println!(
        "    insertion, chunked: {:.2} ms/frame; one hash map: {:.2} ms/frame (plain / chunked {:.2}×)",
        ic * 1e3,
        ip * 1e3,
        ip / ic
    );
    // Every pixel reads 4 B depth + 3 B colour + 1 B label and writes one 16 B slot.
    let bw = copy_bandwidth();
    let floor_ms = (cam.width * cam.height) as f64 * 24.0 / (bw * 1e9) * 1e3;
    println!(
        "  floor: {:.2} ms/frame at the measured {:.1} GB/s copy bandwidth (24 B per pixel); \
         this mapper is {:.1}× above it",
        floor_ms,
        bw,
        full * 1e3 / floor_ms
    );
    Ok(())
}

/// Part 3: plane-sweep stereo with the default settings on the sequence's first key frames
/// that have their neighbours.
fn stereo(seq: &Sequence, rounds: usize) -> Result<()> {
    use navone_mapper::config::StereoConfig;
    use navone_mapper::depth::multiview::{key_frames, load_scaled, ScaledFrame};
    use navone_mapper::depth::planesweep::PlaneSweep;
    use navone_mapper::depth::{DepthEstimator, DepthView};
    let cfg = StereoConfig::default();
    let Some((key, nbs)) = key_frames(seq, &cfg)
        .into_iter()
        .find(|(_, n)| !n.is_empty())
    else {
        println!(
            "part 3: no key frame with {} neighbours in this sequence",
            cfg.neighbours
        );
        return Ok(());
    };
    let cam = seq.camera;
    let key_frame = load_scaled(seq, key, cfg.scale)?;
    let nb_frames: Vec<ScaledFrame> = nbs
        .iter()
        .map(|&j| load_scaled(seq, j, cfg.scale))
        .collect::<Result<_, _>>()?;
    let views: Vec<DepthView> = nb_frames.iter().map(|f| f.depth_view()).collect();
    let kv = key_frame.depth_view();
    let small = *kv.camera;
    let mut sweep = PlaneSweep::new(cfg.clone());
    let mut out = vec![0f32; kv.gray.len()];
    let mut times = Vec::new();
    for _ in 0..rounds {
        let t = Instant::now();
        sweep.estimate(&kv, &views, &mut out);
        times.push(t.elapsed().as_secs_f64());
    }
    let s = median(&mut times);
    let evals = sweep.last_evaluations();
    println!(
        "part 3: plane sweep, {}×{} frames matched at {}×{} (scale {}), {} hypotheses, {} neighbours",
        cam.width, cam.height, small.width, small.height, cfg.scale, cfg.hypotheses, nbs.len()
    );
    println!(
        "  {:.3} s per key frame = {:.2} key frames/s; {} pixel-hypothesis evaluations per key frame \
         ({:.1} M/s); {} of {} pixels kept",
        s,
        1.0 / s,
        evals,
        evals as f64 / s / 1e6,
        sweep.last.kept,
        kv.gray.len()
    );
    Ok(())
}
