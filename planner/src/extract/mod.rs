//! The Path Extractor (paper §4.4, Appendix C.1): goal = argmax of the goal map, a cost map
//! from the path map and occupancy, A* over 8-connected cells, snapping of unreachable goals
//! and blocked starts, and line-of-sight thinning into waypoints.
//!
//! Two cost models: `paper` (`g(n') = g(n) + C(n')`, Euclidean heuristic — as published) and
//! `geometric` (`C(n')` times the step length, octile heuristic scaled by the smallest cell
//! cost: admissible and consistent, so its paths are optimal). The search runs on a reusable
//! [`Extractor`] workspace: repeated plans on one map size allocate nothing.

mod scan;
mod search;
mod waypoints;

use crate::open_list::OpenList;
use navone_runtime::raster::NEIGHBOURS_8 as NEIGHBOURS;
use scan::{bad_probability, scan};
use search::huge_page_vec;
use serde::{Deserialize, Serialize};
use thiserror::Error;
pub use waypoints::{line_of_sight, simplify_into, SHORTCUT_CLEARANCE_CAP};

/// Cost of an obstacle cell.
pub const C_OBS: f32 = 1000.0;
/// ε of `1 / (P_path + ε)`.
pub const EPSILON: f32 = 0.01;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum CostModel {
    /// `g(n') = g(n) + C(n')`, Euclidean heuristic: as published.
    #[default]
    Paper,
    /// The cell cost times the step length, octile heuristic: optimal paths.
    Geometric,
}

impl CostModel {
    pub fn name(self) -> &'static str {
        match self {
            CostModel::Paper => "paper",
            CostModel::Geometric => "geometric",
        }
    }
}

/// The inputs of one extraction, row-major, all `width × height`.
#[derive(Debug, Clone, Copy)]
pub struct Grid<'a> {
    pub width: usize,
    pub height: usize,
    /// P_path in [0, 1].
    pub path_prob: &'a [f32],
    /// P_goal in [0, 1].
    pub goal_prob: &'a [f32],
    /// Where a path may go: 0 not, anything else yes (`occupancy::traversable` makes it
    /// from a map's occupancy layer, with unknown space lethal or not).
    pub occ: &'a [u8],
}

#[derive(Debug, Error, PartialEq)]
pub enum ExtractError {
    #[error("{what} has {found} cells; expected {width}×{height} = {}", width * height)]
    Size {
        what: &'static str,
        found: usize,
        width: usize,
        height: usize,
    },
    #[error("the grid is {0}×{1}; expected at least 1×1")]
    Empty(usize, usize),
    #[error("{what} is {value} at row {row}, column {col}; expected a probability in [0, 1]")]
    BadProbability {
        what: &'static str,
        row: usize,
        col: usize,
        value: f32,
    },
    #[error("start (row {0}, column {1}) is outside the {2}×{3} grid")]
    StartOutside(i64, i64, usize, usize),
    #[error("the occupancy map has no free cell")]
    NoFreeCell,
}

/// A cell as `(row, col)`.
pub type Cell = (u32, u32);

/// What an extraction found.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct Extraction {
    pub cost_model: CostModel,
    /// Cells from start to goal, both included.
    pub path: Vec<Cell>,
    /// Line-of-sight waypoints on the occupancy map (start and goal included).
    pub waypoints: Vec<Cell>,
    pub total_cost: f64,
    /// Argmax of the goal map.
    pub predicted_goal: Cell,
    /// The goal planned to (differs from `predicted_goal` when snapped).
    pub goal: Cell,
    pub goal_snapped: bool,
    pub requested_start: Cell,
    pub start: Cell,
    pub start_snapped: bool,
    /// Obstacle cells on the path (`C_obs` is finite, so a path may cross some).
    pub obstacle_cells_crossed: usize,
    /// Cells taken off the open list.
    pub expanded: usize,
}

/// Search state of one cell: path cost, parent, and `mark` — `2·generation` once reached in
/// the current search, `2·generation + 1` once closed, anything else untouched.
#[derive(Debug, Clone, Copy, Default)]
struct Node {
    g: f64,
    parent: u32,
    mark: u32,
}

/// The reusable search workspace. It keeps the free-space components of the last occupancy
/// map it saw, so that replanning on an unchanged map costs one comparison of the map, two
/// passes over the probability maps and the search itself.
#[derive(Default)]
pub struct Extractor {
    width: usize,
    height: usize,
    /// Per-cell search state in one array, so that relaxing a neighbour touches one cache
    /// line rather than three.
    nodes: Vec<Node>,
    /// The occupancy map the labels were computed for.
    occ: Vec<u8>,
    /// 8-connected free-space component of every cell (0 for obstacles).
    label: Vec<u32>,
    /// Distance of every cell to the nearest obstacle cell, in cells.
    clearance: Vec<f32>,
    /// Cells that cost `C_OBS`: obstacles and, with an inflation, free cells too close to
    /// one; computed for `blocked_inflation` whenever the map or the inflation changes.
    blocked: Vec<bool>,
    blocked_inflation: f32,
    /// Free cells closer than this to an obstacle (cells) cost `C_OBS` too: the robot's
    /// radius plus a margin, as a global planner's inflation layer. 0 (the default) is the
    /// paper's formulation; the runtime's planner node sets it for its robot (in metres,
    /// through [`Extractor::inflation_m`], which `Plan::extract` converts for each map).
    pub inflation: f32,
    pub inflation_m: f64,
    queue: Vec<u32>,
    generation: u32,
    /// Entries are pushed again when a cheaper way is found; stale ones are skipped.
    open: OpenList,
}

/// Checks the grid's sizes, its probability maps and the start; returns the path map's
/// maximum and the argmax of the goal map (its first maximal cell: the predicted goal).
fn check(grid: &Grid, start: (i64, i64)) -> Result<(f32, usize), ExtractError> {
    let (w, h) = (grid.width, grid.height);
    if w == 0 || h == 0 {
        return Err(ExtractError::Empty(w, h));
    }
    for (what, len) in [
        ("path map", grid.path_prob.len()),
        ("goal map", grid.goal_prob.len()),
        ("occupancy map", grid.occ.len()),
    ] {
        if len != w * h {
            return Err(ExtractError::Size {
                what,
                found: len,
                width: w,
                height: h,
            });
        }
    }
    let (path_ok, p_max, _) = scan(grid.path_prob);
    if !path_ok {
        return Err(bad_probability("path probability", grid.path_prob, w));
    }
    let (goal_ok, _, predicted) = scan(grid.goal_prob);
    if !goal_ok {
        return Err(bad_probability("goal probability", grid.goal_prob, w));
    }
    if start.0 < 0 || start.1 < 0 || start.0 >= h as i64 || start.1 >= w as i64 {
        return Err(ExtractError::StartOutside(start.0, start.1, w, h));
    }
    Ok((p_max, predicted))
}

/// The cell nearest to `from` (Euclidean, the first of equals) for which `ok` holds.
fn nearest(w: usize, h: usize, ok: impl Fn(usize) -> bool, from: usize) -> Option<usize> {
    let (fr, fc) = ((from / w) as i64, (from % w) as i64);
    (0..w * h).filter(|&i| ok(i)).min_by_key(|&i| {
        let (r, c) = ((i / w) as i64, (i % w) as i64);
        (r - fr).pow(2) + (c - fc).pow(2)
    })
}

impl Extractor {
    pub fn new() -> Self {
        Self::default()
    }

    fn prepare(&mut self, w: usize, h: usize) {
        let n = w * h;
        if self.width != w || self.height != h || self.nodes.len() != n {
            self.width = w;
            self.height = h;
            self.nodes = huge_page_vec(n, Node::default());
            self.open = OpenList::with_capacity(n);
            self.occ.clear();
            self.label = vec![0; n];
            self.queue = Vec::with_capacity(n);
            self.generation = 0;
        }
        self.generation += 1;
        if self.generation >= u32::MAX / 2 {
            self.nodes.fill(Node::default());
            self.generation = 1;
        }
    }

    /// Labels the 8-connected free components of `occ` and measures its clearance, unless it
    /// is the map labelled last; then marks the blocked cells, unless neither the map nor
    /// the inflation changed.
    fn label_components(&mut self, occ: &[u8]) {
        if self.occ.as_slice() != occ {
            self.label_new_map(occ);
        } else if self.blocked_inflation == self.inflation && self.blocked.len() == occ.len() {
            return;
        }
        self.blocked.clear();
        let inflation = self.inflation;
        self.blocked.extend(
            occ.iter()
                .zip(&self.clearance)
                .map(|(&o, &c)| o == 0 || c < inflation),
        );
        self.blocked_inflation = inflation;
    }

    fn label_new_map(&mut self, occ: &[u8]) {
        self.occ.clear();
        self.occ.extend_from_slice(occ);
        let (w, h) = (self.width, self.height);
        let obstacles = image::GrayImage::from_fn(w as u32, h as u32, |x, y| {
            image::Luma([if occ[y as usize * w + x as usize] == 0 {
                255
            } else {
                0
            }])
        });
        self.clearance =
            imageproc::distance_transform::euclidean_squared_distance_transform(&obstacles)
                .pixels()
                .map(|p| (p.0[0] as f32).sqrt())
                .collect();
        self.label.fill(0);
        let mut next = 0u32;
        for seed in 0..w * h {
            if occ[seed] == 0 || self.label[seed] != 0 {
                continue;
            }
            next += 1;
            self.label[seed] = next;
            self.queue.clear();
            self.queue.push(seed as u32);
            let mut head = 0;
            while head < self.queue.len() {
                let i = self.queue[head] as usize;
                head += 1;
                let (r, c) = ((i / w) as i64, (i % w) as i64);
                for (dr, dc) in NEIGHBOURS {
                    let (nr, nc) = (r + dr, c + dc);
                    if nr < 0 || nc < 0 || nr >= h as i64 || nc >= w as i64 {
                        continue;
                    }
                    let j = nr as usize * w + nc as usize;
                    if occ[j] != 0 && self.label[j] == 0 {
                        self.label[j] = next;
                        self.queue.push(j as u32);
                    }
                }
            }
        }
    }

    /// Plans from `start` and returns a new [`Extraction`].
    pub fn extract(
        &mut self,
        grid: &Grid,
        start: (i64, i64),
        model: CostModel,
    ) -> Result<Extraction, ExtractError> {
        let mut out = Extraction::default();
        self.extract_into(grid, start, model, &mut out)?;
        Ok(out)
    }

    /// Plans from `start` (row, col) into `out`, reusing its buffers: once the workspace and
    /// `out` have seen a map of this size, planning allocates nothing.
    pub fn extract_into(
        &mut self,
        grid: &Grid,
        start: (i64, i64),
        model: CostModel,
        out: &mut Extraction,
    ) -> Result<(), ExtractError> {
        let (p_max, predicted) = check(grid, start)?;
        let (w, h) = (grid.width, grid.height);
        self.prepare(w, h);
        self.label_components(grid.occ);
        let requested_start = start.0 as usize * w + start.1 as usize;
        let s = self.free_start(grid.occ, requested_start)?;
        let goal = self.reachable_goal(s, predicted);
        let expanded = self.search(model, grid.path_prob, s, goal, p_max);
        let cell = |i: usize| ((i / w) as u32, (i % w) as u32);
        self.trace_path(s, goal, w, &mut out.path);
        out.cost_model = model;
        out.total_cost = self.nodes[goal].g;
        out.predicted_goal = cell(predicted);
        out.goal = cell(goal);
        out.goal_snapped = goal != predicted;
        out.requested_start = cell(requested_start);
        out.start = cell(s);
        out.start_snapped = s != requested_start;
        out.obstacle_cells_crossed = out
            .path
            .iter()
            .filter(|&&(r, c)| grid.occ[r as usize * w + c as usize] == 0)
            .count();
        out.expanded = expanded;
        simplify_into(&out.path, grid.occ, &self.clearance, w, &mut out.waypoints);
        Ok(())
    }

    /// The requested start, or the free cell nearest to it.
    fn free_start(&self, occ: &[u8], requested: usize) -> Result<usize, ExtractError> {
        if occ[requested] != 0 {
            return Ok(requested);
        }
        nearest(self.width, self.height, |i| occ[i] != 0, requested).ok_or(ExtractError::NoFreeCell)
    }

    /// The goal to plan to: the predicted cell if the robot can reach it and, with an
    /// inflation, stop there with its clearance (a goal beside furniture is one it can never
    /// stop at); else the nearest such cell; else the nearest reachable one.
    fn reachable_goal(&self, s: usize, predicted: usize) -> usize {
        let (label, clearance, inflation) = (&self.label, &self.clearance, self.inflation);
        let reachable = |i: usize| label[i] == label[s];
        let roomy = |i: usize| reachable(i) && clearance[i] >= inflation;
        let near = |ok: &dyn Fn(usize) -> bool| nearest(self.width, self.height, ok, predicted);
        // Without an inflation `roomy` is `reachable`: one search either way.
        if roomy(predicted) {
            predicted
        } else if let Some(g) = near(&roomy) {
            g
        } else if reachable(predicted) {
            predicted
        } else {
            near(&reachable).expect("the start's component holds the start")
        }
    }

    /// The searched path from `s` to `goal`, start first, into `path`. Every cell is
    /// reachable (C_obs is finite), so the goal was closed.
    fn trace_path(&self, s: usize, goal: usize, w: usize, path: &mut Vec<Cell>) {
        let cell = |i: usize| ((i / w) as u32, (i % w) as u32);
        path.clear();
        let mut i = goal;
        path.push(cell(i));
        while i != s {
            i = self.nodes[i].parent as usize;
            path.push(cell(i));
        }
        path.reverse();
    }

    /// The search alone, as the `pathfinding` side of `bench extract` runs it: from cell `s`
    /// to cell `goal` on the grid's costs, without the checks of the maps, the goal's
    /// argmax, snapping or the path's waypoints; returns the path cost. Only the geometric
    /// heuristic reads the path map's maximum first (the paper model gets the bound 1,
    /// which sizes the open list's window only).
    pub(crate) fn search_cost(
        &mut self,
        grid: &Grid,
        s: usize,
        goal: usize,
        model: CostModel,
    ) -> f64 {
        self.prepare(grid.width, grid.height);
        self.label_components(grid.occ);
        let p_max = match model {
            CostModel::Paper => 1.0,
            CostModel::Geometric => scan(grid.path_prob).1,
        };
        self.search(model, grid.path_prob, s, goal, p_max);
        self.nodes[goal].g
    }
}

#[cfg(test)]
mod tests {
    use super::scan::scan_floats;
    use super::search::SQRT2;
    use super::waypoints::segment_all;
    use super::*;

    struct Case {
        w: usize,
        h: usize,
        path: Vec<f32>,
        goal: Vec<f32>,
        occ: Vec<u8>,
    }

    impl Case {
        fn open(w: usize, h: usize) -> Self {
            Case {
                w,
                h,
                path: vec![0.0; w * h],
                goal: vec![0.0; w * h],
                occ: vec![255; w * h],
            }
        }
        fn goal_at(mut self, r: usize, c: usize) -> Self {
            self.goal[r * self.w + c] = 1.0;
            self
        }
        fn wall(mut self, cells: impl IntoIterator<Item = (usize, usize)>) -> Self {
            for (r, c) in cells {
                self.occ[r * self.w + c] = 0;
            }
            self
        }
        fn grid(&self) -> Grid<'_> {
            Grid {
                width: self.w,
                height: self.h,
                path_prob: &self.path,
                goal_prob: &self.goal,
                occ: &self.occ,
            }
        }
    }

    /// Reference: plain Dijkstra with the geometric step costs.
    fn dijkstra(case: &Case, s: usize, t: usize) -> f64 {
        let g = case.grid();
        let n = g.width * g.height;
        let cost: Vec<f64> = (0..n)
            .map(|i| {
                if g.occ[i] == 0 {
                    C_OBS as f64
                } else {
                    (1.0 / (g.path_prob[i] + EPSILON)) as f64
                }
            })
            .collect();
        let mut dist = vec![f64::INFINITY; n];
        let mut done = vec![false; n];
        dist[s] = 0.0;
        for _ in 0..n {
            let u = (0..n)
                .filter(|&i| !done[i])
                .min_by(|&a, &b| dist[a].total_cmp(&dist[b]))
                .unwrap();
            done[u] = true;
            let (r, c) = ((u / g.width) as i64, (u % g.width) as i64);
            for dr in -1..=1i64 {
                for dc in -1..=1i64 {
                    let (nr, nc) = (r + dr, c + dc);
                    if (dr, dc) == (0, 0)
                        || nr < 0
                        || nc < 0
                        || nr >= g.height as i64
                        || nc >= g.width as i64
                    {
                        continue;
                    }
                    let v = nr as usize * g.width + nc as usize;
                    let step = if dr != 0 && dc != 0 {
                        cost[v] * SQRT2
                    } else {
                        cost[v]
                    };
                    dist[v] = dist[v].min(dist[u] + step);
                }
            }
        }
        dist[t]
    }

    fn lcg(seed: &mut u64) -> f32 {
        *seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((*seed >> 40) as f32) / (1u64 << 24) as f32
    }

    #[test]
    fn geometric_cost_equals_brute_force_dijkstra() {
        let mut seed = 17u64;
        let mut ex = Extractor::new();
        let mut compared = 0;
        for trial in 0..25 {
            let (w, h) = (5 + trial % 7, 4 + trial % 5);
            let mut case = Case::open(w, h);
            for i in 0..w * h {
                case.path[i] = lcg(&mut seed);
                if lcg(&mut seed) < 0.2 {
                    case.occ[i] = 0;
                }
            }
            let (s, t) = (0usize, w * h - 1);
            case.occ[s] = 255;
            case.occ[t] = 255;
            case.goal[t] = 1.0;
            let e = ex
                .extract(&case.grid(), (0, 0), CostModel::Geometric)
                .unwrap();
            if e.goal_snapped {
                // The goal cell is free: snapped only when walls cut it off from the start.
                assert_ne!(
                    ex.label[s], ex.label[t],
                    "trial {trial}: a reachable goal was snapped"
                );
                continue;
            }
            let want = dijkstra(&case, s, t);
            assert!(
                (e.total_cost - want).abs() < 1e-6 * want.max(1.0),
                "trial {trial}: {} vs {want}",
                e.total_cost
            );
            compared += 1;
        }
        assert!(compared >= 20, "only {compared} of 25 trials compared");
    }

    fn assert_connected(path: &[Cell]) {
        for p in path.windows(2) {
            let (dr, dc) = (
                (p[1].0 as i64 - p[0].0 as i64).abs(),
                (p[1].1 as i64 - p[0].1 as i64).abs(),
            );
            assert!(dr <= 1 && dc <= 1 && (dr, dc) != (0, 0), "{p:?}");
        }
    }

    #[test]
    fn paper_path_is_connected_and_ends_at_the_goal() {
        let case = Case::open(30, 20)
            .goal_at(15, 25)
            .wall((0..15).map(|r| (r, 12)));
        let e = Extractor::new()
            .extract(&case.grid(), (2, 2), CostModel::Paper)
            .unwrap();
        assert_eq!(e.path[0], (2, 2));
        assert_eq!(*e.path.last().unwrap(), (15, 25));
        assert_connected(&e.path);
        assert_eq!(
            e.obstacle_cells_crossed, 0,
            "going round the wall is cheaper than through"
        );
        assert!(!e.goal_snapped && !e.start_snapped);
        // Every waypoint segment is in line of sight.
        for s in e.waypoints.windows(2) {
            assert!(line_of_sight(s[0], s[1], &case.occ, 30));
        }
        assert!(e.waypoints.len() >= 3 && e.waypoints.len() < e.path.len());
    }

    #[test]
    fn unreachable_or_blocked_goal_is_snapped() {
        // Goal inside a closed box: snapped to the nearest cell outside it.
        let mut walls = Vec::new();
        for k in 8..=12 {
            walls.extend([(8, k), (12, k), (k, 8), (k, 12)]);
        }
        let case = Case::open(20, 20).goal_at(10, 10).wall(walls);
        let e = Extractor::new()
            .extract(&case.grid(), (0, 0), CostModel::Geometric)
            .unwrap();
        assert!(e.goal_snapped);
        assert_eq!(e.predicted_goal, (10, 10));
        let (r, c) = e.goal;
        assert!(!(8..=12).contains(&r) || !(8..=12).contains(&c));
        assert!(
            (r as i64 - 10).abs().max((c as i64 - 10).abs()) == 3,
            "nearest outside: {:?}",
            e.goal
        );
        // Goal on an obstacle: the nearest free cell, the first of the four at distance 1
        // in row-major order.
        let case = Case::open(10, 10).goal_at(5, 5).wall([(5, 5)]);
        let e = Extractor::new()
            .extract(&case.grid(), (0, 0), CostModel::Paper)
            .unwrap();
        assert!(e.goal_snapped);
        assert_eq!(e.goal, (4, 5));
        assert_eq!(*e.path.last().unwrap(), (4, 5));
        assert_eq!(e.obstacle_cells_crossed, 0);
    }

    #[test]
    fn a_changed_map_of_the_same_size_is_planned_on_afresh() {
        // A wall with a gap at the bottom, then the same size with the gap moved to the top:
        // a reused workspace must plan on the new map exactly as a fresh one does.
        let first = Case::open(30, 20)
            .goal_at(10, 25)
            .wall((0..16).map(|r| (r, 15)));
        let second = Case::open(30, 20)
            .goal_at(10, 25)
            .wall((4..20).map(|r| (r, 15)));
        let mut reused = Extractor::new();
        reused.inflation = 1.0;
        for model in [CostModel::Paper, CostModel::Geometric] {
            reused.extract(&first.grid(), (10, 2), model).unwrap();
            let got = reused.extract(&second.grid(), (10, 2), model).unwrap();
            let mut fresh = Extractor::new();
            fresh.inflation = 1.0;
            let want = fresh.extract(&second.grid(), (10, 2), model).unwrap();
            assert_eq!(got, want, "{model:?}");
            assert_eq!(got.obstacle_cells_crossed, 0);
            // Through the new gap (rows 0..4), not the old one.
            assert!(
                got.path.iter().any(|&(r, c)| c == 15 && r < 4),
                "{:?}",
                got.path
            );
        }
    }

    #[test]
    fn start_on_an_obstacle_is_snapped() {
        let case = Case::open(10, 10)
            .goal_at(9, 9)
            .wall([(0, 0), (0, 1), (1, 0)]);
        let e = Extractor::new()
            .extract(&case.grid(), (0, 0), CostModel::Paper)
            .unwrap();
        assert!(e.start_snapped);
        assert_eq!(e.requested_start, (0, 0));
        assert_eq!(e.start, (1, 1));
        assert_eq!(e.path[0], (1, 1));
    }

    #[test]
    fn start_equal_to_goal() {
        let case = Case::open(6, 6).goal_at(3, 3);
        let e = Extractor::new()
            .extract(&case.grid(), (3, 3), CostModel::Geometric)
            .unwrap();
        assert_eq!(e.path, vec![(3, 3)]);
        assert_eq!(e.total_cost, 0.0);
        assert_eq!(e.waypoints, vec![(3, 3)]);
    }

    /// The bit-pattern scan agrees with plain float comparisons on the check, the maximum
    /// and the first position of the maximum, in blocks and in the tail, at the edges of
    /// [0, 1] and past them.
    #[test]
    fn scan_matches_float_comparisons() {
        let mut seed = 7u64;
        for len in [1, 5, 1024, 3000, 4096] {
            let base: Vec<f32> = (0..len).map(|_| lcg(&mut seed) * 0.5).collect();
            for (at, v) in [
                (None, 0.0),
                (Some(len / 2), 1.0),
                (Some(len - 1), 0.75),
                (Some(len / 3), -0.0),
                (Some(len / 3), f32::NAN),
                (Some(len - 1), 1.000_000_1),
                (Some(0), -1e-9),
                (Some(len / 2), f32::INFINITY),
            ] {
                let mut p = base.clone();
                if let Some(i) = at {
                    p[i] = v;
                    // A tie elsewhere: the first occurrence must be reported.
                    if v == 0.75 || v == 1.0 {
                        p[len / 4] = v;
                    }
                }
                let (ok, max, arg) = scan(&p);
                let (fok, fmax, farg) = scan_floats(&p);
                assert_eq!(ok, fok, "len {len}, {v} at {at:?}");
                if ok {
                    assert_eq!((max, arg), (fmax, farg), "len {len}, {v} at {at:?}");
                }
            }
        }
    }

    #[test]
    fn bad_inputs_are_refused() {
        let mut ex = Extractor::new();
        let all_blocked = Case::open(4, 4)
            .goal_at(1, 1)
            .wall((0..4).flat_map(|r| (0..4).map(move |c| (r, c))));
        assert_eq!(
            ex.extract(&all_blocked.grid(), (0, 0), CostModel::Paper),
            Err(ExtractError::NoFreeCell)
        );
        let mut nan = Case::open(4, 4).goal_at(1, 1);
        nan.path[6] = f32::NAN;
        let err = ex
            .extract(&nan.grid(), (0, 0), CostModel::Paper)
            .unwrap_err();
        assert!(
            err.to_string()
                .contains("path probability is NaN at row 1, column 2"),
            "{err}"
        );
        let mut big = Case::open(4, 4).goal_at(1, 1);
        big.goal[3] = 1.5;
        let err = ex
            .extract(&big.grid(), (0, 0), CostModel::Paper)
            .unwrap_err();
        assert!(
            err.to_string()
                .contains("goal probability is 1.5 at row 0, column 3"),
            "{err}"
        );
        let ok = Case::open(4, 4).goal_at(1, 1);
        assert!(matches!(
            ex.extract(&ok.grid(), (4, 0), CostModel::Paper),
            Err(ExtractError::StartOutside(4, 0, 4, 4))
        ));
        let short = Grid {
            occ: &ok.occ[..10],
            ..ok.grid()
        };
        assert!(matches!(
            ex.extract(&short, (0, 0), CostModel::Paper),
            Err(ExtractError::Size {
                what: "occupancy map",
                ..
            })
        ));
    }

    #[test]
    fn path_prefers_high_probability_cells() {
        // A cheap corridor along row 5 with a detour: the path follows it.
        let mut case = Case::open(20, 11).goal_at(5, 19);
        for c in 0..20 {
            case.path[5 * 20 + c] = 1.0;
        }
        let e = Extractor::new()
            .extract(&case.grid(), (5, 0), CostModel::Geometric)
            .unwrap();
        assert!(e.path.iter().all(|&(r, _)| r == 5));
        assert!((e.total_cost - 19.0 / 1.01).abs() < 1e-4);
    }

    #[test]
    fn inflation_keeps_the_path_and_the_goal_clear_of_obstacles() {
        // A wall across the middle with a wide gap; the goal's peak sits against the wall.
        let wall: Vec<(usize, usize)> = (0..40)
            .filter(|c| !(14..26).contains(c))
            .map(|c| (20, c))
            .collect();
        let case = Case::open(40, 40).goal_at(21, 5).wall(wall);
        let mut ex = Extractor::new();
        let plain = ex
            .extract(&case.grid(), (5, 5), CostModel::Geometric)
            .unwrap();
        assert_eq!(plain.goal, (21, 5), "without inflation the peak is kept");
        ex.inflation = 3.0;
        let out = ex
            .extract(&case.grid(), (5, 5), CostModel::Geometric)
            .unwrap();
        let clear = |(r, c): Cell| {
            case.occ
                .iter()
                .enumerate()
                .filter(|(_, &v)| v == 0)
                .map(|(i, _)| {
                    (((i / 40) as f64 - r as f64).powi(2) + ((i % 40) as f64 - c as f64).powi(2))
                        .sqrt()
                })
                .fold(f64::INFINITY, f64::min)
        };
        assert!(
            out.goal_snapped && clear(out.goal) >= 3.0,
            "goal {:?}",
            out.goal
        );
        for &cell in &out.path {
            assert!(
                clear(cell) >= 3.0,
                "path cell {cell:?} is {} cells from the wall",
                clear(cell)
            );
        }
        // Shortcuts keep the clearance of the path they replace.
        for w in out.waypoints.windows(2) {
            assert!(segment_all(
                w[0],
                w[1],
                |i| clear(((i / 40) as u32, (i % 40) as u32)) >= 3.0 - 1e-6,
                40
            ));
        }
    }
}
