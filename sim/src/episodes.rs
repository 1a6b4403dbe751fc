//! Episode sampling in one house: goals on free floor beside a landmark that the
//! instruction can single out, starts on free floor with a random yaw, shortest paths that
//! keep 0.275 m from obstacles with lengths drawn around R2R-TopDown's, and sparse waypoints.

use crate::furnish::Object;
use crate::grid::{polyline_cells_length, waypoints, Cell, Clearance, Tree, STEP};
use crate::house::House;
use crate::instruction::LANDMARKS;
use crate::layout::METERS_PER_PIXEL;
use rand::seq::SliceRandom;
use rand::Rng;
use rand_distr::{Distribution, LogNormal};

/// Paths keep this centre-to-centre distance in cells from obstacle cells (0.3 m): at least
/// 0.275 m from an obstacle's edge, so a robot of radius 0.18 m passes with 9 cm to spare.
pub const PATH_CLEARANCE: f32 = 6.0;
/// Starts stand at least this far from obstacle cells (0.35 m).
const START_CLEARANCE: f32 = 7.0;
/// Path length bounds, metres.
pub const MIN_LEN_M: f64 = 3.0;
pub const MAX_LEN_M: f64 = 25.0;

/// A goal: an object and the free cell beside it where the robot should stop.
#[derive(Debug, Clone)]
pub struct GoalSpot {
    pub object: usize,
    pub cell: Cell,
}

/// One sampled route.
#[derive(Debug, Clone)]
pub struct Trajectory {
    pub start: Cell,
    pub yaw: f64,
    pub goal: GoalSpot,
    /// Dense cell path, start first.
    pub dense: Vec<Cell>,
    /// Sparse waypoints about 0.5–1 m apart, start and goal included.
    pub waypoints: Vec<Cell>,
}

impl Trajectory {
    pub fn length_m(&self) -> f64 {
        polyline_cells_length(&self.waypoints) * METERS_PER_PIXEL
    }
}

/// Objects an instruction can single out: landmark categories whose (category, room kind)
/// pair occurs once in the house, so "the toilet in the bathroom" names exactly one object.
pub fn identifiable(house: &House) -> Vec<&Object> {
    let kind = |o: &Object| house.plan.rooms[o.room].kind;
    house
        .objects
        .iter()
        .filter(|o| o.on_top_of.is_none() && LANDMARKS.contains(&o.category))
        .filter(|o| {
            house
                .objects
                .iter()
                .filter(|p| p.category == o.category && kind(p) == kind(o))
                .count()
                == 1
        })
        .collect()
}

/// The free cell in the object's room closest to the object (0.15–0.7 m from it) with path
/// clearance.
pub fn goal_spot(house: &House, rooms: &[i16], clear: &Clearance, o: &Object) -> Option<GoalSpot> {
    let w = house.plan.width;
    let area = o.rect.grow(14);
    let mut best: Option<(f64, Cell)> = None;
    for (r, c) in area.cells() {
        if r < 0 || c < 0 || r >= house.plan.height || c >= w {
            continue;
        }
        if rooms[(r * w + c) as usize] != o.room as i16 || clear.at((r, c)) < PATH_CLEARANCE {
            continue;
        }
        let d = o.rect.distance_to(r as f64 + 0.5, c as f64 + 0.5);
        if (3.0..=14.0).contains(&d) && best.is_none_or(|b| d < b.0) {
            best = Some((d, (r, c)));
        }
    }
    best.map(|(_, cell)| GoalSpot { object: o.id, cell })
}

/// Samples up to `count` trajectories, a few starts per goal search.
pub fn sample(
    rng: &mut impl Rng,
    house: &House,
    rooms: &[i16],
    clear: &Clearance,
    count: usize,
) -> Vec<Trajectory> {
    let mut spots: Vec<GoalSpot> = identifiable(house)
        .into_iter()
        .filter_map(|o| goal_spot(house, rooms, clear, o))
        .collect();
    let mut out = Vec::new();
    if spots.is_empty() {
        return out;
    }
    // Lengths around R2R-TopDown's mean of 9.6 m. The target is the cell-path length;
    // thinning to waypoints cuts corners and shortens routes by about 5 %, hence 10.1.
    let lengths =
        LogNormal::new(10.1f64.ln() - 0.5 * 0.33f64.powi(2), 0.33).expect("valid log-normal");
    let mut searches = 0;
    let mut target: Option<f64> = None;
    let mut misses = 0;
    while out.len() < count && searches < count * 4 + 20 {
        if searches % spots.len() == 0 {
            spots.shuffle(rng);
        }
        let spot = spots[searches % spots.len()].clone();
        searches += 1;
        let tree = Tree::search(clear, spot.cell, PATH_CLEARANCE);
        let mut starts: Vec<Cell> = tree
            .reached()
            .copied()
            .filter(|&c| clear.at(c) >= START_CLEARANCE)
            .collect();
        if starts.is_empty() {
            continue;
        }
        starts.sort_unstable();
        for _ in 0..3 {
            if out.len() >= count {
                break;
            }
            // A length that this goal cannot give is kept for the next goals (a small house
            // region has no long routes), so that long routes are not under-sampled.
            let want = *target
                .get_or_insert_with(|| lengths.sample(rng).clamp(MIN_LEN_M + 0.5, MAX_LEN_M - 1.0));
            let mut best: Option<(f64, Cell)> = None;
            for _ in 0..300 {
                let c = starts[rng.random_range(0..starts.len())];
                let len = tree.cost(c).unwrap_or(0) as f64 / STEP as f64 * METERS_PER_PIXEL;
                let err = (len - want).abs();
                if best.is_none_or(|b| err < b.0) {
                    best = Some((err, c));
                }
                if err < 0.3 {
                    break;
                }
            }
            let Some((err, start)) = best else { continue };
            if err > 1.5 {
                misses += 1;
                if misses >= 6 {
                    target = None;
                    misses = 0;
                }
                break;
            }
            target = None;
            misses = 0;
            let Some(dense) = tree.path(start) else {
                continue;
            };
            // Segments between waypoints keep the path's clearance too.
            let wps = waypoints(&dense, clear, 10.0, 20.0, PATH_CLEARANCE);
            let traj = Trajectory {
                start,
                yaw: rng.random_range(-std::f64::consts::PI..std::f64::consts::PI),
                goal: spot.clone(),
                dense,
                waypoints: wps,
            };
            let len = traj.length_m();
            if (MIN_LEN_M..=MAX_LEN_M).contains(&len) {
                out.push(traj);
            }
        }
    }
    out
}
