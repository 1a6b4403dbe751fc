//! Planning on the occupancy grid for dataset generation: Euclidean clearance to the nearest
//! obstacle, shortest paths that keep a clearance (Dijkstra from the goal, so one search
//! serves many starts), line of sight, and thinning a pixel path into R2R-style waypoints.

use image::{GrayImage, Luma};
use navone_runtime::map::OCC_FREE;
use navone_runtime::raster::{segment, NEIGHBOURS_8};
use navone_runtime::TopDownMap;
use std::collections::HashMap;

pub type Cell = (i32, i32);

/// Cost of a straight step; diagonal steps cost 141.
pub const STEP: u32 = 100;
const DIAG: u32 = 141;

/// Distance in cells from every cell to the nearest obstacle (outside the map counts as
/// obstacle).
pub struct Clearance {
    pub width: i32,
    pub height: i32,
    dist: Vec<f32>,
}

impl Clearance {
    pub fn of(map: &TopDownMap) -> Self {
        let (w, h) = (map.width() as i32, map.height() as i32);
        // Pad by one obstacle ring so that the map edge is an obstacle.
        let obstacles = GrayImage::from_fn(w as u32 + 2, h as u32 + 2, |x, y| {
            let inside = x >= 1 && y >= 1 && x <= w as u32 && y <= h as u32;
            let free = inside && map.occ.get_pixel(x - 1, y - 1).0[0] == OCC_FREE;
            Luma([if free { 0 } else { 255 }])
        });
        let sq = imageproc::distance_transform::euclidean_squared_distance_transform(&obstacles);
        let mut dist = Vec::with_capacity((w * h) as usize);
        for y in 0..h as u32 {
            for x in 0..w as u32 {
                dist.push(sq.get_pixel(x + 1, y + 1).0[0].sqrt() as f32);
            }
        }
        Self {
            width: w,
            height: h,
            dist,
        }
    }

    pub fn at(&self, (r, c): Cell) -> f32 {
        if r < 0 || c < 0 || r >= self.height || c >= self.width {
            0.0
        } else {
            self.dist[(r * self.width + c) as usize]
        }
    }
}

/// Parents of a Dijkstra search from a goal over cells with clearance ≥ `min_clear`; follow
/// them from any reached cell to get its shortest path to the goal.
pub struct Tree {
    pub goal: Cell,
    parents: HashMap<Cell, (Cell, u32)>,
}

impl Tree {
    pub fn search(clear: &Clearance, goal: Cell, min_clear: f32) -> Self {
        let ok = |c: Cell| clear.at(c) >= min_clear;
        let parents = pathfinding::directed::dijkstra::dijkstra_all(&goal, |&(r, c)| {
            let mut next = Vec::with_capacity(8);
            for (dr, dc) in NEIGHBOURS_8.map(|(r, c)| (r as i32, c as i32)) {
                let n = (r + dr, c + dc);
                // Diagonal steps only where both side cells are passable (no corner cutting).
                let diag = dr != 0 && dc != 0;
                if ok(n) && (!diag || (ok((r + dr, c)) && ok((r, c + dc)))) {
                    next.push((n, if diag { DIAG } else { STEP }));
                }
            }
            next
        });
        Self { goal, parents }
    }

    /// Path cost in units of [`STEP`] per cell, `None` if unreachable.
    pub fn cost(&self, from: Cell) -> Option<u32> {
        if from == self.goal {
            return Some(0);
        }
        self.parents.get(&from).map(|p| p.1)
    }

    /// The shortest path from `from` to the goal, both ends included.
    pub fn path(&self, from: Cell) -> Option<Vec<Cell>> {
        self.cost(from)?;
        let mut out = vec![from];
        let mut cur = from;
        while cur != self.goal {
            cur = self.parents[&cur].0;
            out.push(cur);
        }
        Some(out)
    }

    pub fn reached(&self) -> impl Iterator<Item = &Cell> {
        self.parents.keys()
    }
}

/// Cells on the straight segment between two cells (Bresenham, both ends included).
pub fn line_cells(a: Cell, b: Cell) -> impl Iterator<Item = Cell> {
    segment((a.0 as i64, a.1 as i64), (b.0 as i64, b.1 as i64)).map(|(r, c)| (r as i32, c as i32))
}

/// Whether every cell of the segment satisfies `ok`.
pub fn line_of_sight(a: Cell, b: Cell, ok: impl Fn(Cell) -> bool) -> bool {
    line_cells(a, b).all(ok)
}

/// Thins a dense path into waypoints about `min_gap`–`max_gap` cells apart such that every
/// segment between consecutive waypoints keeps clearance ≥ `seg_clear`. The first and last
/// cells are always kept.
pub fn waypoints(
    path: &[Cell],
    clear: &Clearance,
    min_gap: f64,
    max_gap: f64,
    seg_clear: f32,
) -> Vec<Cell> {
    let mut out = vec![path[0]];
    let mut i = 0;
    let dist = |a: Cell, b: Cell| ((a.0 - b.0) as f64).hypot((a.1 - b.1) as f64);
    while i + 1 < path.len() {
        let mut best = i + 1;
        for j in i + 1..path.len() {
            let d = dist(path[i], path[j]);
            if d > max_gap {
                break;
            }
            if line_of_sight(path[i], path[j], |c| clear.at(c) >= seg_clear) {
                best = j;
            } else if d >= min_gap {
                break;
            }
        }
        i = best;
        out.push(path[i]);
    }
    out
}

/// Length of a cell polyline in cells.
pub fn polyline_cells_length(points: &[Cell]) -> f64 {
    points
        .windows(2)
        .map(|w| ((w[1].0 - w[0].0) as f64).hypot((w[1].1 - w[0].1) as f64))
        .sum()
}
