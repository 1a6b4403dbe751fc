//! The live explorer (the paper's Step 1 on the mapper's growing map): the nearest place the
//! robot's footprint can reach beside a frontier of the map's unknown space, as a plan the
//! controller drives like any other (through unknown space where need be: the controller
//! itself only enters cells seen to be free). A target the robot cannot get to, or whose
//! frontier is still there once it has arrived, is blacklisted; exploration is done when no
//! frontier is left or ten targets in a row add under 1 % of the seen area
//! (`navone_runtime::frontier`, which the simulator's offline explorer shares).

use crate::extract::{CostModel, Extractor};
use crate::planner::{Plan, PlanError};
use navone_runtime::frontier::{disc, FrontierGrid, Progress, StopRule};
use navone_runtime::map::{footprint_fits, OCC_FREE};
use navone_runtime::{Pixel, Pose, TopDownMap, UnknownCells};

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExploreConfig {
    /// The footprint: targets and the way to them keep this far from every obstacle seen, m.
    pub robot_radius_m: f64,
    /// A target is a reachable cell within this distance of a frontier, m.
    pub reach_m: f64,
    /// Frontier cells within this distance of a visited or unreachable target are not
    /// chased again, m.
    pub blacklist_m: f64,
    /// Where the robot was blocked on its way, the unseen space it was about to enter is
    /// closed for later ways within this distance, m (something there the camera cannot
    /// map, such as a curtain or glass, would otherwise draw the robot back again and again).
    pub closed_m: f64,
    pub stop: StopRule,
}

impl Default for ExploreConfig {
    fn default() -> Self {
        Self {
            robot_radius_m: 0.18,
            reach_m: 0.5,
            blacklist_m: 1.0,
            closed_m: 0.3,
            stop: StopRule::default(),
        }
    }
}

/// What to do next.
#[derive(Debug)]
pub enum Step {
    /// Drive this plan to the next target.
    Goto(Box<Plan>),
    /// Exploration is over.
    Done(Done),
}

/// Why exploration is over.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Done {
    /// No frontier is left that the robot can reach.
    NoFrontier,
    /// The last targets added too little ([`StopRule`]).
    Stalled,
}

pub struct Explorer {
    cfg: ExploreConfig,
    extractor: Extractor,
    progress: Progress,
    /// The target of the last plan (world `(x, z)`) and the free cells seen when it was
    /// chosen.
    target: Option<((f64, f64), usize)>,
    /// Once over, exploration stays over.
    finished: Option<Done>,
    /// The way of the last plan (world waypoints).
    way: Vec<[f64; 3]>,
    /// Unseen places the robot was blocked before (world `(x, z)`).
    closed: Vec<(f64, f64)>,
}

impl Explorer {
    pub fn new(cfg: ExploreConfig) -> Self {
        let mut extractor = Extractor::new();
        extractor.inflation_m = cfg.robot_radius_m;
        Self {
            cfg,
            extractor,
            progress: Progress::new(cfg.blacklist_m, cfg.stop),
            target: None,
            finished: None,
            way: Vec::new(),
            closed: Vec::new(),
        }
    }

    /// Targets reached so far.
    pub fn targets(&self) -> usize {
        self.progress.targets()
    }

    /// The robot cannot get to the last target on `map`: its frontier is blacklisted, and
    /// the first unseen place on the way there is closed to later ways.
    pub fn unreachable(&mut self, map: &TopDownMap) {
        if let Some((at, _)) = self.target.take() {
            self.progress.give_up(at);
        }
        if let Some(p) = first_unseen(map, &self.way) {
            self.closed.push(p);
        }
    }

    /// Why exploration is over, once it is.
    pub fn finished(&self) -> Option<Done> {
        self.finished
    }

    /// The map changed on the way: the same target if it still is one the robot can get
    /// to on the new map from `start`, else the nearest (the last one is not counted as
    /// visited).
    pub fn replan(&mut self, map: &TopDownMap, start: &Pose) -> Result<Step, PlanError> {
        self.advance(map, start, false)
    }

    /// The next step on `map` from `start`: at the start, and whenever the robot has reached
    /// the last plan's target and looked around there.
    pub fn next(&mut self, map: &TopDownMap, start: &Pose) -> Result<Step, PlanError> {
        self.advance(map, start, true)
    }

    fn advance(
        &mut self,
        map: &TopDownMap,
        start: &Pose,
        arrived: bool,
    ) -> Result<Step, PlanError> {
        if let Some(done) = self.finished {
            return Ok(Step::Done(done));
        }
        let step = self.choose(map, start, arrived)?;
        if let Step::Done(done) = step {
            self.finished = Some(done);
        }
        Ok(step)
    }

    fn choose(&mut self, map: &TopDownMap, start: &Pose, arrived: bool) -> Result<Step, PlanError> {
        let seen = map.occ.as_raw().iter().filter(|&&v| v == OCC_FREE).count();
        let mut kept = None;
        match self.target.take() {
            Some((at, before)) if arrived => {
                if self.progress.visited(at, seen.saturating_sub(before), seen) {
                    return Ok(Step::Done(Done::Stalled));
                }
            }
            other => kept = other,
        }
        let (w, h) = (map.width() as usize, map.height() as usize);
        let t = map.transform();
        let radius = self.cfg.robot_radius_m / t.meters_per_pixel;
        let mut passable = footprint_fits(map, radius);
        for &(x, z) in &self.closed {
            let p = t.world_to_pixel(x, z);
            let r = self.cfg.closed_m / t.meters_per_pixel;
            disc((w, h), (p.row, p.col), r, |j| passable[j] = false);
        }
        let blacklist = self.progress.blacklist(&t, w, h);
        let grid = FrontierGrid {
            width: w,
            height: h,
            occ: map.occ.as_raw(),
            passable: &passable,
            blacklist: &blacklist,
            seen_targets: true,
        };
        let cell_of = |x: f64, z: f64| {
            let p = t.world_to_pixel(x, z);
            let (r, c) = (p.row.clamp(0, h as i64 - 1), p.col.clamp(0, w as i64 - 1));
            r as usize * w + c as usize
        };
        let from = cell_of(start.position.x, start.position.z);
        let reach = (self.cfg.reach_m / t.meters_per_pixel).ceil() as i64;
        let kept = kept
            .map(|((x, z), before)| (cell_of(x, z), before))
            .filter(|&(cell, _)| grid.still_target(from, cell, reach));
        let (target, before) = match kept {
            Some(k) => k,
            None => match grid.nearest_target(from, reach) {
                Some(path) => (*path.last().expect("a path ends at its target"), seen),
                None => return Ok(Step::Done(Done::NoFrontier)),
            },
        };
        let mut goal = vec![0f32; w * h];
        goal[target] = 1.0;
        // No path belief: every cell costs the same, so the extractor finds the shortest way.
        let maps = (vec![0f32; w * h], goal);
        let traversable = UnknownCells::Traversable;
        let plan = Plan::extract(
            &mut self.extractor,
            map,
            maps,
            start,
            CostModel::Geometric,
            traversable,
        )?;
        let centre = t.pixel_center_to_world(Pixel::new((target / w) as i64, (target % w) as i64));
        self.target = Some(((centre.x, centre.y), before));
        self.way.clone_from(&plan.waypoints);
        Ok(Step::Goto(Box::new(plan)))
    }
}

/// The first point along `way` (world waypoints, sampled every half cell) on a cell `map`
/// has not seen.
fn first_unseen(map: &TopDownMap, way: &[[f64; 3]]) -> Option<(f64, f64)> {
    let t = map.transform();
    let step = t.meters_per_pixel / 2.0;
    way.windows(2).find_map(|s| {
        let (a, b) = (s[0], s[1]);
        let n = ((b[0] - a[0]).hypot(b[2] - a[2]) / step).ceil().max(1.0) as usize;
        (0..=n).find_map(|i| {
            let f = i as f64 / n as f64;
            let (x, z) = (a[0] + f * (b[0] - a[0]), a[2] + f * (b[2] - a[2]));
            let cell = t.world_to_pixel(x, z);
            (map.contains(cell) && !map.is_observed(cell)).then_some((x, z))
        })
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::{GrayImage, Luma, RgbImage};
    use navone_runtime::map::{OCC_OBSTACLE, OCC_UNKNOWN};
    use navone_runtime::{MapMeta, FLOOR, WALL};

    /// A map of 5 cm cells from rows of `.` free, `#` obstacle, `?` unknown, each character
    /// a block of `k × k` cells.
    fn map(rows: &[&str], k: u32) -> TopDownMap {
        let (w, h) = (rows[0].len() as u32 * k, rows.len() as u32 * k);
        let at = |x: u32, y: u32| rows[(y / k) as usize].as_bytes()[(x / k) as usize];
        let occ = GrayImage::from_fn(w, h, |x, y| {
            Luma([match at(x, y) {
                b'.' => OCC_FREE,
                b'#' => OCC_OBSTACLE,
                _ => OCC_UNKNOWN,
            }])
        });
        let sem = GrayImage::from_fn(w, h, |x, y| {
            Luma([if at(x, y) == b'#' { WALL } else { FLOOR }])
        });
        let meta = MapMeta::at_origin(w, h, 0.05);
        TopDownMap::new(meta, RgbImage::new(w, h), sem, occ).unwrap()
    }

    /// Two rooms (blocks of 0.5 m) joined by a door; the far room is still unseen.
    const SEEN_ONE_ROOM: [&str; 7] = [
        "###########",
        "#....#????#",
        "#....#????#",
        "#.....????#",
        "#....#????#",
        "#....#????#",
        "###########",
    ];

    fn plan_of(step: Step) -> Box<Plan> {
        match step {
            Step::Goto(plan) => plan,
            Step::Done(d) => panic!("done ({d:?}) with a frontier left"),
        }
    }

    #[test]
    fn the_first_plan_goes_through_the_door_to_the_unseen_room() {
        let m = map(&SEEN_ONE_ROOM, 10);
        let mut ex = Explorer::new(ExploreConfig::default());
        let start = Pose::from_yaw(1.0, 0.0, 1.0, 0.0);
        let plan = plan_of(ex.next(&m, &start).unwrap());
        let goal = plan.goal;
        // Within reach (0.5 m) of the frontier, the door's far edge (x = 3.0 m, z 1.5 to
        // 2 m), on the near side.
        assert!(
            (2.4..=3.0).contains(&goal[0]) && (1.4..=2.1).contains(&goal[2]),
            "{goal:?}"
        );
        // Every waypoint is on a cell the footprint fits.
        for p in &plan.waypoints[1..] {
            let cell = m.transform().world_to_pixel(p[0], p[2]);
            assert!(m.is_free(cell), "waypoint {p:?} is not on free floor");
        }
    }

    #[test]
    fn an_unreachable_target_is_given_up_and_a_fully_seen_house_is_done() {
        let m = map(&SEEN_ONE_ROOM, 10);
        let mut ex = Explorer::new(ExploreConfig::default());
        let start = Pose::from_yaw(1.0, 0.0, 1.0, 0.0);
        let first = plan_of(ex.next(&m, &start).unwrap()).goal;
        ex.unreachable(&m);
        // The door's frontier is blacklisted; nothing else borders unseen space.
        assert!(
            matches!(ex.next(&m, &start).unwrap(), Step::Done(Done::NoFrontier)),
            "after {first:?}"
        );
        let seen = map(
            &["###########", "#....#....#", "#.........#", "###########"],
            10,
        );
        let mut ex = Explorer::new(ExploreConfig::default());
        assert!(matches!(
            ex.next(&seen, &start).unwrap(),
            Step::Done(Done::NoFrontier)
        ));
        assert_eq!(ex.targets(), 0);
        // Once over it stays over, even if unseen space turns up again.
        assert!(matches!(
            ex.replan(&m, &start).unwrap(),
            Step::Done(Done::NoFrontier)
        ));
        assert_eq!(ex.finished(), Some(Done::NoFrontier));
    }

    /// A door hidden by something the camera cannot map (a curtain): unseen space in the
    /// wall between the seen room and seen floor beyond, which borders more unseen space.
    const CURTAIN: [&str; 7] = [
        "############",
        "#....#...???",
        "#....#...???",
        "#....?...???",
        "#....#...???",
        "#....#...???",
        "############",
    ];

    #[test]
    fn where_the_robot_was_blocked_the_next_way_does_not_go_again() {
        let m = map(&CURTAIN, 10);
        let mut ex = Explorer::new(ExploreConfig::default());
        let start = Pose::from_yaw(1.0, 0.0, 1.75, 0.0);
        // The near side of the door first; once that is given up, the far side through it.
        let through = (0..4).find_map(|_| {
            let way = plan_of(ex.next(&m, &start).unwrap()).waypoints;
            ex.unreachable(&m);
            first_unseen(&m, &way)
        });
        let (x, z) = through.expect("a way through the door");
        assert!((2.4..2.6).contains(&x) && (1.5..2.0).contains(&z), "({x}, {z})");
        // Blocked there: the door is closed to later ways, and nothing else is left.
        assert!(matches!(
            ex.next(&m, &start).unwrap(),
            Step::Done(Done::NoFrontier)
        ));
    }

    #[test]
    fn a_replan_on_a_changed_map_is_no_visit() {
        let m = map(&SEEN_ONE_ROOM, 10);
        let mut ex = Explorer::new(ExploreConfig::default());
        let start = Pose::from_yaw(1.0, 0.0, 1.0, 0.0);
        let first = plan_of(ex.next(&m, &start).unwrap()).goal;
        let again = plan_of(ex.replan(&m, &start).unwrap()).goal;
        assert_eq!(first, again, "the same map, the same target");
        assert_eq!(ex.targets(), 0, "a replan is not an arrival");
        // Arrived: the door's frontier is visited (and not chased again), nothing is left.
        assert!(matches!(
            ex.next(&m, &start).unwrap(),
            Step::Done(Done::NoFrontier)
        ));
        assert_eq!(ex.targets(), 1);
    }

    #[test]
    fn a_door_narrower_than_the_robot_is_no_way_through() {
        // A 1 m thick wall with a 0.25 m gap (5 cells) for a robot of radius 0.18 m: the
        // frontier at its far end is out of reach from the near room.
        let mut m = map(
            &[
                "############",
                "#....##????#",
                "#....##????#",
                "#....##????#",
                "#....##????#",
                "############",
            ],
            10,
        );
        for y in 22..27 {
            for x in 50..70 {
                m.occ.put_pixel(x, y, Luma([OCC_FREE]));
            }
        }
        let mut ex = Explorer::new(ExploreConfig::default());
        let start = Pose::from_yaw(1.0, 0.0, 1.0, 0.0);
        match ex.next(&m, &start).unwrap() {
            Step::Done(Done::NoFrontier) => {}
            Step::Goto(p) => panic!(
                "planned to {:?} through a gap the robot cannot pass",
                p.goal
            ),
            Step::Done(d) => panic!("{d:?}"),
        }
        // A robot half as wide gets through.
        let narrow = ExploreConfig {
            robot_radius_m: 0.1,
            ..Default::default()
        };
        let step = Explorer::new(narrow).next(&m, &start).unwrap();
        assert!(plan_of(step).goal[0] > 2.5);
    }
}
