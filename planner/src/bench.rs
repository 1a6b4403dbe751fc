//! `navone-planner bench extract`: this project's A* against the `pathfinding` crate's on the
//! same grid and costs, in one run, with medians, the ratio and a check that both found
//! paths of equal cost. The grid is a building of walled rooms joined by doors, with a
//! predicted-looking path map (a tube along one route plus low noise).

use crate::eval::quantile;
use crate::extract::{CostModel, Extractor, Grid, EPSILON};
use image::{GrayImage, Luma, RgbImage};
use navone_runtime::{MapMeta, TopDownMap};
use ordered_float::OrderedFloat;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::fmt::Write;
use std::time::Instant;

pub struct BenchGrid {
    pub n: usize,
    pub path_prob: Vec<f32>,
    pub goal_prob: Vec<f32>,
    pub occ: Vec<u8>,
    pub start: (i64, i64),
}

impl BenchGrid {
    pub fn grid(&self) -> Grid<'_> {
        Grid {
            width: self.n,
            height: self.n,
            path_prob: &self.path_prob,
            goal_prob: &self.goal_prob,
            occ: &self.occ,
        }
    }

    /// The building as a top-down map of 0.05 m cells: its occupancy, floor and wall
    /// semantics, and a colour gradient for RGB (what `bench model` plans on).
    pub fn top_down_map(&self) -> TopDownMap {
        let g = self.n as u32;
        let occ = GrayImage::from_fn(g, g, |x, y| Luma([self.occ[(y * g + x) as usize]]));
        let sem = GrayImage::from_fn(g, g, |x, y| {
            Luma([if occ.get_pixel(x, y).0[0] == 255 {
                2
            } else {
                1
            }])
        });
        let rgb = RgbImage::from_fn(g, g, |x, y| {
            image::Rgb([(x * 7 % 255) as u8, (y * 5 % 255) as u8, 128])
        });
        let meta = MapMeta::at_origin(g, g, 0.05);
        TopDownMap::new(meta, rgb, sem, occ).expect("the bench map's layers share its size")
    }

    /// An `n`×`n` building: 6×6 rooms, walls n/128 thick, one door per wall.
    pub fn building(n: usize, seed: u64) -> BenchGrid {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut occ = vec![255u8; n * n];
        let room = n / 6;
        let t = (n / 128).max(1);
        let door = (n / 24).max(3);
        for k in 0..=6 {
            let line = (k * room).min(n - t);
            for a in 0..n {
                for d in 0..t {
                    occ[(line + d) * n + a] = 0;
                    occ[a * n + line + d] = 0;
                }
            }
        }
        for k in 1..6 {
            for j in 0..6 {
                let line = k * room;
                let at = j * room + t + rng.random_range(0..room - 2 * t - door);
                for a in at..at + door {
                    for d in 0..t {
                        occ[(line + d) * n + a] = 0xff;
                        occ[a * n + line + d] = 0xff;
                    }
                }
            }
        }
        let start = ((room / 2) as i64, (room / 2) as i64);
        let goal = (n - room / 2, n - room / 2);
        let mut goal_prob = vec![0f32; n * n];
        goal_prob[goal.0 * n + goal.1] = 1.0;
        // The route: the shortest path with no path belief; the predicted map: a tube of
        // probability 0.9 around it, noise up to 0.05 elsewhere.
        let blank = vec![0f32; n * n];
        let g = Grid {
            width: n,
            height: n,
            path_prob: &blank,
            goal_prob: &goal_prob,
            occ: &occ,
        };
        let route = Extractor::new()
            .extract(&g, start, CostModel::Geometric)
            .expect("the bench building is connected");
        let mut path_prob: Vec<f32> = (0..n * n).map(|_| rng.random_range(0.0..0.05)).collect();
        let r = (n / 128).max(1) as i64 * 2;
        for &(pr, pc) in &route.path {
            for dr in -r..=r {
                for dc in -r..=r {
                    let (y, x) = (pr as i64 + dr, pc as i64 + dc);
                    if y >= 0 && x >= 0 && (y as usize) < n && (x as usize) < n {
                        path_prob[y as usize * n + x as usize] = 0.9;
                    }
                }
            }
        }
        BenchGrid {
            n,
            path_prob,
            goal_prob,
            occ,
            start,
        }
    }
}

/// The same search written against `pathfinding::directed::astar`, on the same cost map and
/// heuristics. Returns the path cost.
pub fn pathfinding_astar(
    g: &Grid,
    start: (i64, i64),
    goal: (usize, usize),
    model: CostModel,
) -> Option<f64> {
    let (w, h) = (g.width, g.height);
    // Costs as the extractor computes them: on the fly, with the smallest cell cost from one
    // pass over the path map. This side is given the goal and does no validation: it is the
    // search alone, against the whole of an extraction on ours.
    let cost = |i: usize| {
        if g.occ[i] == 0 {
            crate::extract::C_OBS
        } else {
            1.0 / (g.path_prob[i] + EPSILON)
        }
    };
    // Only the geometric heuristic needs the smallest cell cost.
    let c_min = match model {
        CostModel::Geometric => {
            let p_max = g.path_prob.iter().copied().fold(0.0f32, f32::max);
            1.0 / (p_max as f64 + EPSILON as f64)
        }
        CostModel::Paper => 0.0,
    };
    let (gr, gc) = (goal.0 as f64, goal.1 as f64);
    let s = start.0 as usize * w + start.1 as usize;
    let t = goal.0 * w + goal.1;
    let result = pathfinding::directed::astar::astar(
        &s,
        |&u| {
            let (r, c) = ((u / w) as i64, (u % w) as i64);
            let cost = &cost;
            navone_runtime::raster::NEIGHBOURS_8
                .into_iter()
                .filter_map(move |(dr, dc)| {
                    let (nr, nc) = (r + dr, c + dc);
                    if nr < 0 || nc < 0 || nr >= h as i64 || nc >= w as i64 {
                        return None;
                    }
                    let v = nr as usize * w + nc as usize;
                    let step = match model {
                        CostModel::Geometric if dr != 0 && dc != 0 => {
                            cost(v) as f64 * std::f64::consts::SQRT_2
                        }
                        _ => cost(v) as f64,
                    };
                    Some((v, OrderedFloat(step)))
                })
        },
        |&u| {
            let (dr, dc) = (((u / w) as f64 - gr).abs(), ((u % w) as f64 - gc).abs());
            OrderedFloat(match model {
                CostModel::Paper => dr.hypot(dc),
                CostModel::Geometric => {
                    (dr.max(dc) + (std::f64::consts::SQRT_2 - 1.0) * dr.min(dc)) * c_min
                }
            })
        },
        |&u| u == t,
    );
    result.map(|(_, c)| c.0)
}

/// Evicts the caches: writes one byte per line of a buffer larger than L2 and the share of a
/// shared L3 that one search could find warm.
fn flush_caches(buffer: &mut [u8]) {
    for (i, b) in buffer.iter_mut().step_by(64).enumerate() {
        *b = b.wrapping_add(i as u8);
    }
    std::hint::black_box(&buffer);
}

/// The time (ms) of one call of `f`.
fn time_ms(f: impl FnOnce()) -> f64 {
    let t0 = Instant::now();
    f();
    t0.elapsed().as_secs_f64() * 1e3
}

/// The median time (ms) of `f` over `reps` calls.
fn median_ms(reps: usize, mut f: impl FnMut()) -> f64 {
    let times: Vec<f64> = (0..reps).map(|_| time_ms(&mut f)).collect();
    quantile(&times, 0.5)
}

/// Runs the comparison and returns the printed table; `Err` names a size whose costs
/// disagree. Each case is timed three ways:
/// - *extract*: a whole extraction here (both maps checked, the goal's argmax, the search,
///   the path and its waypoints) against pathfinding's bare search, each side's repetitions
///   in a block after a warm-up (replanning back to back);
/// - *search*: the search alone on both sides, like for like, in blocks as well;
/// - *cold*: the whole extraction against pathfinding's search, interleaved, with the caches
///   flushed before every call (a planner node, whose network pass between two plans evicts
///   the search's working set).
pub fn run(sizes: &[usize], reps: usize) -> Result<String, String> {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:<6} {:<10} {:>8} {:>8} {:>8} {:>8} {:>8} {:>9} {:>8} {:>7} {:>9} {:>6}",
        "grid",
        "cost",
        "extract",
        "search",
        "pathfd",
        "ratio",
        "search",
        "cold ext",
        "pathfd",
        "ratio",
        "expanded",
        "equal"
    );
    let _ = writeln!(
        s,
        "{:<6} {:<10} {:>8} {:>8} {:>8} {:>8} {:>8} {:>9} {:>8} {:>7} {:>9} {:>6}",
        "", "", "ms", "ms", "ms", "extract", "ratio", "ms", "ms", "", "", ""
    );
    let mut flush = vec![0u8; 64 << 20];
    for &n in sizes {
        let b = BenchGrid::building(n, 7);
        let g = b.grid();
        let mut ex = Extractor::new();
        for model in [CostModel::Geometric, CostModel::Paper] {
            let mut out = crate::extract::Extraction::default();
            // The warm-up reports a failure; the timed repetitions plan the same case again.
            ex.extract_into(&g, b.start, model, &mut out)
                .map_err(|e| e.to_string())?;
            let ours_warm = median_ms(reps, || {
                ex.extract_into(&g, b.start, model, &mut out)
                    .expect("planned in the warm-up");
            });
            let goal = (out.goal.0 as usize, out.goal.1 as usize);
            let (s_cell, t_cell) = (
                out.start.0 as usize * n + out.start.1 as usize,
                goal.0 * n + goal.1,
            );
            let search_cost = ex.search_cost(&g, s_cell, t_cell, model);
            let search_warm = median_ms(reps, || {
                std::hint::black_box(ex.search_cost(&g, s_cell, t_cell, model));
            });
            let theirs_cost =
                pathfinding_astar(&g, b.start, goal, model).ok_or("pathfinding found no path")?;
            let theirs = || {
                std::hint::black_box(pathfinding_astar(&g, b.start, goal, model));
            };
            let theirs_warm = median_ms(reps, theirs);
            let (mut ours_cold, mut theirs_cold) = (Vec::new(), Vec::new());
            for _ in 0..reps {
                flush_caches(&mut flush);
                ours_cold.push(time_ms(|| {
                    ex.extract_into(&g, b.start, model, &mut out)
                        .expect("planned in the warm-up");
                }));
                flush_caches(&mut flush);
                theirs_cold.push(time_ms(theirs));
            }
            let (ours_cold, theirs_cold) = (quantile(&ours_cold, 0.5), quantile(&theirs_cold, 0.5));
            let same = |a: f64| (a - theirs_cost).abs() <= 1e-9 * theirs_cost.max(1.0);
            let equal = same(out.total_cost) && same(search_cost);
            let _ = writeln!(
                s,
                "{:<6} {:<10} {:>8.3} {:>8.3} {:>8.3} {:>7.2}x {:>7.2}x {:>9.3} {:>8.3} {:>6.2}x {:>9} {:>6}",
                n,
                model.name(),
                ours_warm,
                search_warm,
                theirs_warm,
                theirs_warm / ours_warm,
                theirs_warm / search_warm,
                ours_cold,
                theirs_cold,
                theirs_cold / ours_cold,
                out.expanded,
                if equal { "yes" } else { "no" }
            );
            if !equal {
                let _ = writeln!(
                    s,
                    "       {} costs: ours {:.3} (search alone {search_cost:.3}), pathfinding {theirs_cost:.3}",
                    model.name(),
                    out.total_cost
                );
            }
            if model == CostModel::Geometric && !equal {
                return Err(format!(
                    "{n}×{n}: geometric costs differ: ours {} vs pathfinding {theirs_cost}\n{s}",
                    out.total_cost
                ));
            }
        }
    }
    Ok(s)
}
