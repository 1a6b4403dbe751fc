//! Frontier exploration (Yamauchi 1997; the paper's Step 1) on an occupancy grid: the place
//! to go next, the targets not to chase again, and when to stop; the explorers decide with it.
//! It stands on `navone-runtime` only; it must not depend on a transport, a node or the supervisor.
//!
//! On a grid of what has been seen (free, obstacle, unknown), the target is the nearest
//! place the robot can reach next to a frontier (a seen-free cell beside unseen space). The
//! simulator's offline explorer and the planner node's live explorer both run on it.

use navone_runtime::geometry::GridTransform;
use navone_runtime::occupancy::{OCC_FREE, OCC_OBSTACLE, OCC_UNKNOWN};
use navone_runtime::raster::{disc, index, segment};
use std::collections::VecDeque;

/// The search's step order (which decides between targets equally far): the 4 sides, then
/// the diagonals, in the order the simulator's explorer has always used, so that its
/// recorded sequences stay as they were.
const STEPS: [(i64, i64); 8] = [
    (0, 1),
    (0, -1),
    (1, 0),
    (-1, 0),
    (1, 1),
    (1, -1),
    (-1, 1),
    (-1, -1),
];

/// The value of cell `(r, c)` of a `width`-wide grid, if it is inside.
fn value(occ: &[u8], width: usize, p: (i64, i64)) -> Option<u8> {
    index((width, occ.len() / width), p).map(|j| occ[j])
}

/// The values of the cells on the straight segment from `from` to cell `j` of a
/// `width`-wide grid (`None` beyond its edge), drawn from its lower end so that a line is
/// the same cells both ways: a target sees its frontier exactly when the frontier is in the
/// target's sight.
fn along(
    occ: &[u8],
    width: usize,
    from: (i64, i64),
    j: usize,
) -> impl Iterator<Item = Option<u8>> + '_ {
    let to = ((j / width) as i64, (j % width) as i64);
    segment(from.min(to), from.max(to)).map(move |p| value(occ, width, p))
}

/// Whether cell `j` and every cell on the straight segment to it from `from` are seen free.
fn in_sight(occ: &[u8], width: usize, from: (i64, i64), j: usize) -> bool {
    along(occ, width, from, j).all(|v| v == Some(OCC_FREE))
}

/// Whether the straight segment from `from` to cell `j` crosses a cell seen to be an
/// obstacle.
fn walled_off(occ: &[u8], width: usize, from: (i64, i64), j: usize) -> bool {
    along(occ, width, from, j).any(|v| v == Some(OCC_OBSTACLE))
}

/// Whether cell `(r, c)` of a `width`-wide grid is unseen; beyond the grid's edge is unseen
/// too: a live map ends where the camera's view ends.
fn unseen(occ: &[u8], width: usize, p: (i64, i64)) -> bool {
    value(occ, width, p).is_none_or(|v| v == OCC_UNKNOWN)
}

/// Whether cell `j` could be a frontier: seen free with an unseen side.
fn beside_unseen(occ: &[u8], width: usize, j: usize) -> bool {
    let (r, c) = ((j / width) as i64, (j % width) as i64);
    occ[j] == OCC_FREE
        && STEPS[..4]
            .iter()
            .any(|&(dr, dc)| unseen(occ, width, (r + dr, c + dc)))
}

/// One search's inputs, row-major, all `width × height`.
#[derive(Debug, Clone, Copy)]
pub struct FrontierGrid<'a> {
    pub width: usize,
    pub height: usize,
    /// What has been seen: `OCC_FREE`, `OCC_OBSTACLE` or `OCC_UNKNOWN` per cell.
    pub occ: &'a [u8],
    /// Where the robot's footprint fits (clear of every known obstacle).
    pub passable: &'a [bool],
    /// Frontier cells not to chase ([`Progress::blacklist`]).
    pub blacklist: &'a [bool],
    /// Targets, and the way to them, only on cells seen to be free (a robot whose
    /// controller drives only on seen floor: it gets to the edge of what it has seen, looks,
    /// and the map grows), rather than through any cell not seen to be an obstacle (the
    /// simulator's explorer, which knows the house).
    pub seen_only: bool,
    /// A target must see a frontier within reach over seen-free cells (a robot that looks
    /// at a frontier to resolve it: at a place within reach but behind a wall's end it
    /// looks round, sees nothing new and is sent there again), rather than be any cell
    /// within reach (the simulator's explorer, whose recorded sequences stay as they were).
    pub see_frontier: bool,
    /// Frontiers shorter than this many cells are not chased (a few unseen cells at the
    /// foot of furniture are not worth a trip); 1 chases every frontier cell.
    pub min_frontier: usize,
}

impl FrontierGrid<'_> {
    fn at(&self, r: i64, c: i64) -> Option<usize> {
        index((self.width, self.height), (r, c))
    }

    fn unknown(&self, r: i64, c: i64) -> bool {
        unseen(self.occ, self.width, (r, c))
    }

    /// Whether cell `i` is a frontier: seen free, beside unseen space rather than a lone
    /// unseen cell between samples (the unseen side neighbour has at least 5 unseen cells
    /// in its 3×3).
    pub fn is_frontier(&self, i: usize) -> bool {
        if self.occ[i] != OCC_FREE {
            return false;
        }
        let (r, c) = ((i / self.width) as i64, (i % self.width) as i64);
        STEPS[..4].iter().any(|&(dr, dc)| {
            let (ur, uc) = (r + dr, c + dc);
            self.unknown(ur, uc)
                && (-1..=1)
                    .flat_map(|a| (-1..=1).map(move |b| (a, b)))
                    .filter(|&(a, b)| self.unknown(ur + a, uc + b))
                    .count()
                    >= 5
        })
    }

    /// Frontier cells that are not blacklisted and lie in a run (8-connected) of at least
    /// `min_frontier` frontier cells.
    fn chased(&self) -> Vec<bool> {
        let n = self.width * self.height;
        let mut chased: Vec<bool> = (0..n)
            .map(|i| !self.blacklist[i] && self.is_frontier(i))
            .collect();
        if self.min_frontier <= 1 {
            return chased;
        }
        let mut seen = vec![false; n];
        for i in 0..n {
            if !chased[i] || seen[i] {
                continue;
            }
            let (mut run, mut queue) = (vec![i], VecDeque::from([i]));
            seen[i] = true;
            while let Some(j) = queue.pop_front() {
                let (r, c) = ((j / self.width) as i64, (j % self.width) as i64);
                for (dr, dc) in STEPS {
                    if let Some(k) = self.at(r + dr, c + dc).filter(|&k| chased[k] && !seen[k]) {
                        seen[k] = true;
                        run.push(k);
                        queue.push_back(k);
                    }
                }
            }
            if run.len() < self.min_frontier {
                for j in run {
                    chased[j] = false;
                }
            }
        }
        chased
    }

    /// Cells within `reach` cells of a frontier cell that is chased (and in its sight, with
    /// `see_frontier`).
    fn near_frontiers(&self, reach: i64) -> Vec<bool> {
        let chased = self.chased();
        let mut near = vec![false; self.width * self.height];
        for i in (0..near.len()).filter(|&i| chased[i]) {
            let cell = ((i / self.width) as i64, (i % self.width) as i64);
            disc((self.width, self.height), cell, reach as f64, |j| {
                if !near[j] && (!self.see_frontier || in_sight(self.occ, self.width, cell, j)) {
                    near[j] = true;
                }
            });
        }
        near
    }

    /// Whether the robot may move through cell `i`: its footprint fits and nothing seen
    /// blocks it (unseen cells count as passable unless `seen_only`).
    fn open(&self, i: usize) -> bool {
        self.passable[i] && self.occ[i] != OCC_OBSTACLE && self.allowed(i)
    }

    /// The cells from `start` to the nearest cell (in 8-connected steps through open cells,
    /// no corner cut) within `reach` cells of a frontier, other than `start` itself; `None`
    /// when no frontier is left within reach of any cell the robot can get to.
    pub fn nearest_target(&self, start: usize, reach: i64) -> Option<Vec<usize>> {
        self.nearest(&self.near_frontiers(reach), start)
    }

    /// Whether `target` is still a target (within `reach` cells of a frontier not
    /// blacklisted) that the robot can get to from `start`: an explorer keeps its target
    /// while it is, rather than turning to whichever frontier is nearest on each new map.
    pub fn still_target(&self, start: usize, target: usize, reach: i64) -> bool {
        self.keeps(&self.near_frontiers(reach), start, target)
    }

    /// The target to go to from `start`: `kept` while it [still is one](Self::still_target),
    /// else the [nearest](Self::nearest_target); the frontiers are found once for both.
    pub fn target(&self, start: usize, kept: Option<usize>, reach: i64) -> Option<usize> {
        let near = self.near_frontiers(reach);
        kept.filter(|&t| self.keeps(&near, start, t))
            .or_else(|| self.nearest(&near, start)?.last().copied())
    }

    /// Like [`Self::target`], but a new target is the one of least `cost(cell, steps)`
    /// among the target cells out to `slack` steps further from `start` than the nearest
    /// (ties to the first found): an explorer may so prefer a target ahead of the robot to
    /// one a little nearer behind it.
    pub fn target_by(
        &self,
        start: usize,
        kept: Option<usize>,
        reach: i64,
        slack: usize,
        cost: impl Fn(usize, usize) -> f64,
    ) -> Option<usize> {
        let near = self.near_frontiers(reach);
        if let Some(k) = kept.filter(|&t| self.keeps(&near, start, t)) {
            return Some(k);
        }
        self.near_within(&near, start, slack)
            .into_iter()
            .map(|(i, steps)| (i, cost(i, steps)))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(i, _)| i)
    }

    /// The cells of `near` other than `start` that the robot can get to, with their steps
    /// from `start` (breadth first, as [`Self::search`]), out to `slack` steps past the
    /// nearest.
    fn near_within(&self, near: &[bool], start: usize, slack: usize) -> Vec<(usize, usize)> {
        let mut steps = vec![usize::MAX; self.width * self.height];
        steps[start] = 0;
        let mut queue = VecDeque::from([start]);
        let (mut found, mut limit) = (Vec::new(), usize::MAX);
        while let Some(i) = queue.pop_front() {
            if steps[i] > limit {
                break;
            }
            if near[i] && i != start {
                limit = limit.min(steps[i].saturating_add(slack));
                found.push((i, steps[i]));
            }
            self.for_each_step(i, |j| {
                if steps[j] == usize::MAX {
                    steps[j] = steps[i] + 1;
                    queue.push_back(j);
                }
            });
        }
        found
    }

    /// The open cells one step from `i` (8-connected, no corner cut).
    fn for_each_step(&self, i: usize, mut f: impl FnMut(usize)) {
        let (r, c) = ((i / self.width) as i64, (i % self.width) as i64);
        for (dr, dc) in STEPS {
            let Some(j) = self.at(r + dr, c + dc) else {
                continue;
            };
            let side = |r, c| self.at(r, c).is_some_and(|k| self.open(k));
            let corner_ok = dr == 0 || dc == 0 || (side(r + dr, c) && side(r, c + dc));
            if self.open(j) && corner_ok {
                f(j);
            }
        }
    }

    /// The way to the nearest cell of `near` other than `start` (every cell it passes
    /// through is open, so allowed).
    fn nearest(&self, near: &[bool], start: usize) -> Option<Vec<usize>> {
        self.search(start, |i| near[i] && i != start)
    }

    fn keeps(&self, near: &[bool], start: usize, target: usize) -> bool {
        near[target] && self.allowed(target) && self.search(start, |i| i == target).is_some()
    }

    /// Whether cell `i` may be passed or targeted at all: any cell, or with `seen_only` one
    /// seen to be free.
    fn allowed(&self, i: usize) -> bool {
        !self.seen_only || self.occ[i] == OCC_FREE
    }

    /// The cells from `start` to the first cell (breadth first, 8-connected through open
    /// cells, no corner cut) where `stop` holds.
    fn search(&self, start: usize, stop: impl Fn(usize) -> bool) -> Option<Vec<usize>> {
        let mut parent = vec![usize::MAX; self.width * self.height];
        parent[start] = start;
        let mut queue = VecDeque::from([start]);
        while let Some(i) = queue.pop_front() {
            if stop(i) {
                let mut path = vec![i];
                while *path.last().expect("non-empty") != start {
                    path.push(parent[*path.last().expect("non-empty")]);
                }
                path.reverse();
                return Some(path);
            }
            self.for_each_step(i, |j| {
                if parent[j] == usize::MAX {
                    parent[j] = i;
                    queue.push_back(j);
                }
            });
        }
        None
    }
}

/// When exploration has stopped paying: `targets` targets in a row added less than
/// `min_gain` (a fraction of the free area seen so far) between them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StopRule {
    pub targets: usize,
    pub min_gain: f64,
}

impl Default for StopRule {
    fn default() -> Self {
        Self {
            targets: 10,
            min_gain: 0.01,
        }
    }
}

/// What an exploration has done so far: the targets visited or given up on, in the world
/// (so that a map that grows or moves keeps them), around which frontier cells are not
/// chased again, and the free area each visited target added.
#[derive(Debug, Clone)]
pub struct Progress {
    done: Vec<Done>,
    radius_m: f64,
    gains: Vec<usize>,
    rule: StopRule,
}

/// A target visited or given up on.
#[derive(Debug, Clone, Copy)]
struct Done {
    /// World `(x, z)`.
    at: (f64, f64),
    /// Frontier cells within this radius of it are blacklisted, m…
    radius_m: f64,
    /// …those it sees only, when a map to see on is given: the robot looked round there.
    looked: bool,
}

impl Progress {
    /// Frontier cells within `radius_m` of a visited target are blacklisted.
    pub fn new(radius_m: f64, rule: StopRule) -> Self {
        Self {
            done: Vec::new(),
            radius_m,
            gains: Vec::new(),
            rule,
        }
    }

    /// The blacklisted cells of a `width × height` grid on `t`: those whose centre is within
    /// its radius (in whole cells from the target's cell) of a target visited or given up on.
    /// Given `sight` (the grid's occupancy), a visited target spares the frontier cells a
    /// wall hides from it (the straight line from it crosses a cell seen to be an obstacle):
    /// the robot looked round there, so a frontier still there in view, or behind cells not
    /// seen at all (mostly the inside of furniture, whose feet a monocular map draws and
    /// whose tops it does not), is one the camera cannot resolve, but one behind a wall it
    /// has not looked at (house_008's south-west room, whose frontier 1.3-1.5 m from a target
    /// reached outside it was never chased). Sparing the frontier behind unseen cells too (a
    /// draft) left a room unseen when the explore config's budget ran out (94.9 % seen;
    /// 98.7 % with the whole disc). Only cells beside unseen space (the only
    /// ones that can be frontiers) are looked at, which keeps this linear in the frontier's
    /// length, not the disc's area. Without `sight` (the simulator's explorer, whose
    /// recorded sequences stay as they were) every cell within the radius.
    pub fn blacklist(
        &self,
        t: &GridTransform,
        width: usize,
        height: usize,
        sight: Option<&[u8]>,
    ) -> Vec<bool> {
        let mut black = vec![false; width * height];
        for d in &self.done {
            let p = t.world_to_pixel(d.at.0, d.at.1);
            let radius = d.radius_m / t.meters_per_pixel;
            let covers = |j: usize| match sight.filter(|_| d.looked) {
                None => true,
                Some(occ) => {
                    beside_unseen(occ, width, j) && !walled_off(occ, width, (p.row, p.col), j)
                }
            };
            disc((width, height), (p.row, p.col), radius, |j| {
                if !black[j] && covers(j) {
                    black[j] = true;
                }
            });
        }
        black
    }

    /// Targets visited so far.
    pub fn targets(&self) -> usize {
        self.gains.len()
    }

    /// Whether any target has been visited or given up.
    pub fn any_done(&self) -> bool {
        !self.done.is_empty()
    }

    /// Blacklists the frontier within `radius_m` of a target the robot cannot reach (world
    /// `(x, z)`).
    pub fn give_up(&mut self, at: (f64, f64), radius_m: f64) {
        self.done.push(Done {
            at,
            radius_m,
            looked: false,
        });
    }

    /// Records a visited target (world `(x, z)`) that added `gain` free cells to `seen` (free
    /// cells seen in all) and blacklists around it (a frontier still there after looking
    /// around is one the camera cannot resolve); whether exploration should stop.
    pub fn visited(&mut self, at: (f64, f64), gain: usize, seen: usize) -> bool {
        self.done.push(Done {
            at,
            radius_m: self.radius_m,
            looked: true,
        });
        self.gains.push(gain);
        let n = self.rule.targets;
        let recent: usize = self.gains.iter().rev().take(n).sum();
        self.gains.len() >= n && recent < (self.rule.min_gain * seen as f64).ceil() as usize
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A grid from rows of `.` free, `#` obstacle, `?` unknown; every cell passable.
    fn grid(rows: &[&str]) -> (usize, usize, Vec<u8>) {
        let occ = rows
            .iter()
            .flat_map(|r| r.chars())
            .map(|ch| match ch {
                '.' => OCC_FREE,
                '#' => OCC_OBSTACLE,
                _ => OCC_UNKNOWN,
            })
            .collect();
        (rows[0].len(), rows.len(), occ)
    }

    fn search<'a>(
        (w, h, occ): &'a (usize, usize, Vec<u8>),
        passable: &'a [bool],
        blacklist: &'a [bool],
    ) -> FrontierGrid<'a> {
        FrontierGrid {
            width: *w,
            height: *h,
            occ,
            passable,
            blacklist,
            seen_only: false,
            see_frontier: false,
            min_frontier: 1,
        }
    }

    /// Two unseen areas (right, bottom left) and a lone unseen cell at (1, 5).
    const ROOM: [&str; 10] = [
        "############",
        "#....?.....#",
        "#..........#",
        "#.......????",
        "#.......????",
        "#.......????",
        "???........#",
        "???........#",
        "???........#",
        "############",
    ];
    const W: usize = 12;
    const N: usize = W * ROOM.len();

    #[test]
    fn the_target_is_the_nearest_reachable_place_beside_a_frontier() {
        let g = grid(&ROOM);
        let (open, none) = (vec![true; N], vec![false; N]);
        let s = search(&g, &open, &none);
        let frontiers: Vec<usize> = (0..N).filter(|&i| s.is_frontier(i)).collect();
        // The lone unseen cell makes no frontier, nor do the corners of the unseen areas.
        let right = [2 * W + 9, 2 * W + 10, 4 * W + 7, 6 * W + 9, 6 * W + 10];
        let left = [5 * W + 1, 7 * W + 3];
        let mut expected = [&right[..], &left[..]].concat();
        expected.sort();
        assert_eq!(frontiers, expected);
        // From the top right the right-hand area is nearer, from the bottom the other one.
        let path = s.nearest_target(W + 10, 0).unwrap();
        assert_eq!(path, [W + 10, 2 * W + 10]);
        assert_eq!(
            *s.nearest_target(8 * W + 5, 0).unwrap().last().unwrap(),
            7 * W + 3
        );
        // With a reach of one cell the robot stops a cell short of the frontier.
        assert_eq!(
            *s.nearest_target(W + 1, 1).unwrap().last().unwrap(),
            4 * W + 1
        );
    }

    #[test]
    fn a_costlier_nearest_target_gives_way_to_one_within_the_slack() {
        // A corridor with unseen space at both ends: from cell 29 (row 2, column 5) the left
        // end (target 27) is 2 steps away, the right end (target 32) 3.
        let g = grid(&[
            "############",
            "???......???",
            "???......???",
            "???......???",
            "############",
        ]);
        let (open, none) = (vec![true; 60], vec![false; 60]);
        let s = search(&g, &open, &none);
        let steps = |_: usize, n: usize| n as f64;
        assert_eq!(s.target_by(29, None, 0, 5, steps), Some(27), "nearest");
        assert_eq!(s.target_by(29, None, 0, 5, steps), s.target(29, None, 0));
        // A robot facing right: turning round costs more than a step.
        let ahead = |i: usize, n: usize| n as f64 + if i % 12 < 5 { 2.0 } else { 0.0 };
        assert_eq!(s.target_by(29, None, 0, 5, ahead), Some(32));
        assert_eq!(
            s.target_by(29, None, 0, 0, ahead),
            Some(27),
            "beyond the slack"
        );
        // A kept target stays while it is one.
        assert_eq!(s.target_by(29, Some(27), 0, 5, ahead), Some(27));
    }

    /// A live map ends where the camera's view ended: floor seen up to the grid's edge
    /// borders unseen space.
    #[test]
    fn seen_floor_at_the_edge_of_the_grid_is_a_frontier() {
        let g = grid(&["#....", "#....", "#####"]);
        let (open, none) = (vec![true; 15], vec![false; 15]);
        let s = search(&g, &open, &none);
        let frontiers: Vec<usize> = (0..15).filter(|&i| s.is_frontier(i)).collect();
        assert_eq!(frontiers, [1, 2, 3, 4, 9]);
        assert_eq!(s.nearest_target(6, 0).unwrap(), [6, 1]);
        // Another frontier cell stays a target while it is one and can be got to.
        assert!(s.still_target(6, 9, 0));
        assert!(!s.still_target(6, 7, 0), "not beside unseen space");
        let walled = grid(&["#.#.#", "#.#.#", "#####"]);
        let s = search(&walled, &open, &none);
        assert!(s.still_target(6, 1, 0));
        assert!(
            !s.still_target(6, 3, 0),
            "no way from one side of the wall to the other"
        );
        // A robot that drives only on seen floor takes no target on an unseen cell, even
        // one within reach of a frontier, nor a way through unseen cells.
        let g = grid(&["#...?", "#...?", "#####"]);
        let mut s = search(&g, &open, &none);
        assert!(s.still_target(6, 4, 1));
        s.seen_only = true;
        assert!(!s.still_target(6, 4, 1));
        assert!(s.still_target(6, 3, 1));
        let g = grid(&["#.?.#", "#.?.#", "#####"]);
        let mut s = search(&g, &open, &none);
        assert!(s.still_target(6, 3, 0), "through the unseen cells");
        s.seen_only = true;
        assert!(!s.still_target(6, 3, 0), "no seen way there");
    }

    #[test]
    fn a_frontier_shorter_than_asked_is_not_chased() {
        // Unseen space behind a wall, seen through a gap of one cell: a frontier of one.
        let g = grid(&[
            "#########",
            "#...#???#",
            "#....???#",
            "#...#???#",
            "#########",
        ]);
        let (open, none) = (vec![true; 45], vec![false; 45]);
        let mut s = search(&g, &open, &none);
        let frontiers: Vec<usize> = (0..45).filter(|&i| s.is_frontier(i)).collect();
        assert_eq!(frontiers, [22]);
        assert_eq!(s.nearest_target(19, 0).unwrap().last(), Some(&22));
        s.min_frontier = 2;
        assert_eq!(s.nearest_target(19, 0), None);
    }

    #[test]
    fn a_frontier_the_footprint_cannot_get_to_is_not_a_target() {
        let g = grid(&[
            "#########", //
            "#..#..???", //
            "#..#..???", //
            "#.....???", //
            "#########",
        ]);
        // The way through at row 3, column 3 is there but too narrow for the footprint.
        let mut passable = vec![true; 45];
        passable[3 * 9 + 3] = false;
        let none = vec![false; 45];
        assert_eq!(search(&g, &passable, &none).nearest_target(9 + 1, 0), None);
        let open = vec![true; 45];
        let path = search(&g, &open, &none).nearest_target(9 + 1, 0).unwrap();
        assert!(path.contains(&(3 * 9 + 3)), "through the gap: {path:?}");
    }

    #[test]
    fn a_blacklisted_frontier_is_not_chased_again() {
        let g = grid(&ROOM);
        let open = vec![true; N];
        // 10 cm cells: a radius of 2 cells.
        let t = GridTransform::new(-1.0, 3.0, 0.1);
        let mut progress = Progress::new(1.0, StopRule::default());
        let mut order = Vec::new();
        loop {
            let black = progress.blacklist(&t, W, ROOM.len(), Some(&g.2));
            let Some(path) = search(&g, &open, &black).nearest_target(W + 10, 0) else {
                break;
            };
            let target = *path.last().unwrap();
            order.push(target);
            let cell = navone_runtime::Pixel::new((target / W) as i64, (target % W) as i64);
            let p = t.pixel_center_to_world(cell);
            progress.give_up((p.x, p.y), 0.2);
        }
        // Nearest first; giving up on one blacklists the frontier within its own 2 cells of
        // it (the one beside it; not the 1 m of a visited target), not the next one along.
        assert_eq!(
            order,
            [2 * W + 10, 4 * W + 7, 6 * W + 10, 7 * W + 3, 5 * W + 1]
        );
    }

    #[test]
    fn a_target_sees_its_frontier_and_a_visited_one_blacklists_only_what_it_saw() {
        // Two rooms whose top edges are unseen, a wall between them and a door below.
        let rows = [
            "#?????#??????#",
            "#.....#......#",
            "#.....#......#",
            "#.....#......#",
            "#............#",
            "##############",
        ];
        let g = grid(&rows);
        let (w, h) = (g.0, g.1);
        let t = GridTransform::new(0.0, 0.0, 0.1);
        // Looked round at (3, 3), the left room's middle: 1 m takes in both top edges.
        let mut progress = Progress::new(1.0, StopRule::default());
        progress.visited((0.35, 0.35), 0, 40);
        let open = vec![true; w * h];
        let none = vec![false; w * h];
        let frontier: Vec<usize> = (0..w * h)
            .filter(|&i| search(&g, &open, &none).is_frontier(i))
            .collect();
        assert_eq!(
            frontier,
            (w + 1..w + 6).chain(w + 7..w + 13).collect::<Vec<_>>()
        );
        let seen = progress.blacklist(&t, w, h, Some(&g.2));
        let (left, right): (Vec<usize>, Vec<usize>) = frontier.iter().partition(|&&i| i % w < 6);
        assert!(left.iter().all(|&i| seen[i]), "in sight: {left:?}");
        assert!(
            right.iter().all(|&i| !seen[i]),
            "behind the wall: {right:?}"
        );
        // The right room's frontier is the next target, through the door.
        let path = search(&g, &open, &seen)
            .nearest_target(3 * w + 3, 0)
            .unwrap();
        assert!(right.contains(path.last().unwrap()), "{path:?}");
        // Within 3 cells of it, the nearest place is behind the wall, where the robot would
        // see nothing new; a target that must see its frontier is in the right room.
        let mut s = search(&g, &open, &seen);
        let there = *s.nearest_target(3 * w + 3, 3).unwrap().last().unwrap();
        assert!(there % w < 6, "{there}");
        s.see_frontier = true;
        let there = *s.nearest_target(3 * w + 3, 3).unwrap().last().unwrap();
        assert!(there % w > 6, "{there}");
        // Without a map to see on, the whole disc (the simulator's explorer).
        let disc = progress.blacklist(&t, w, h, None);
        assert!(frontier.iter().all(|&i| disc[i]));
        assert_eq!(search(&g, &open, &disc).nearest_target(3 * w + 3, 0), None);
        // A frontier hidden only by unseen cells (round the inside of a piece of furniture
        // whose feet the map has) is blacklisted all round.
        let g = grid(&[
            "#########",
            "#.......#",
            "#.......#",
            "#..???..#",
            "#..???..#",
            "#..???..#",
            "#.......#",
            "#########",
        ]);
        let (w, h) = (g.0, g.1);
        let around: Vec<usize> = (0..w * h)
            .filter(|&i| search(&g, &open[..w * h], &none[..w * h]).is_frontier(i))
            .collect();
        assert_eq!(around.len(), 4, "one beside each side");
        let mut progress = Progress::new(1.0, StopRule::default());
        progress.visited((0.45, 0.15), 0, 40);
        let black = progress.blacklist(&t, w, h, Some(&g.2));
        assert!(around.iter().all(|&i| black[i]), "{around:?}");
    }

    #[test]
    fn exploration_stops_once_ten_targets_in_a_row_add_under_one_percent() {
        let mut p = Progress::new(0.1, StopRule::default());
        // Big gains first, then 10 targets adding 9 cells in all to 1000 seen.
        for (k, gain) in [500, 300, 200].into_iter().enumerate() {
            assert!(!p.visited((k as f64, 0.0), gain, 1000));
        }
        for k in 0..9 {
            assert!(
                !p.visited((10.0 + k as f64, 0.0), 1, 1000),
                "stopped after {} targets",
                k + 4
            );
        }
        // The tenth in a row: 9 + 0 < 1 % of 1000.
        assert!(p.visited((30.0, 0.0), 0, 1000));
        assert_eq!(p.targets(), 13);
        // One good target in the last ten keeps it going.
        let mut q = Progress::new(0.1, StopRule::default());
        q.visited((0.0, 0.0), 50, 1000);
        for k in 1..10 {
            assert!(!q.visited((k as f64, 0.0), 0, 1000));
        }
        assert!(
            q.visited((10.0, 0.0), 0, 1000),
            "the good one has left the window"
        );
    }
}
