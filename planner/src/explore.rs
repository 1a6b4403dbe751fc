//! The live explorer (the paper's Step 1 on the mapper's growing map): the nearest place the
//! robot's footprint can reach that sees a frontier of the map's unknown space, as a plan the
//! controller drives like any other. Targets and ways keep to seen floor, as the controller
//! only drives into cells seen to be free: the robot looks round where it starts, goes to
//! the edge of what it has seen, looks, and the map grows. A target the robot cannot get
//! to, or whose frontier is still there once it has arrived (and no wall hides it from
//! there), is blacklisted; exploration is done when no frontier is left or ten targets in a
//! row add under 1 % of the seen area (`navone_frontier`, which the simulator's
//! offline explorer shares).

use crate::extract::{CostModel, Extractor, EPSILON};
use crate::planner::{Plan, PlanError};
use navone_frontier::{FrontierGrid, Progress, StopRule};
use navone_runtime::geometry::{wrap_angle, yaw_of_direction};
use navone_runtime::map::{clearance_cells, footprint_fits, OCC_FREE, OCC_OBSTACLE};
use navone_runtime::{Pixel, Pose, TopDownMap, UnknownCells};

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExploreConfig {
    /// The footprint: targets and the way to them keep this far from every obstacle seen, m.
    pub robot_radius_m: f64,
    /// …and this much further, so that the controller (which brakes at the footprint) has
    /// room to follow the way, m.
    pub margin_m: f64,
    /// Frontiers shorter than this are not chased, m.
    pub min_frontier_m: f64,
    /// A target is a reachable cell within this distance of a frontier, m.
    pub reach_m: f64,
    /// Frontier cells within this distance of a visited target are not chased again, m,
    /// but for those a wall hides from it. The robot has looked round there: what is still
    /// unseen so close is mostly the inside of furniture, whose feet a monocular map draws
    /// and whose tops it does not (at 1.0 m, one run on house_007 spent its last 40 s
    /// visiting such edges of one room and saw 82.9 % of the house; at 1.5 m, 95.5 %); a
    /// room behind a wall from there it has not looked at ([`Progress::blacklist`]).
    pub blacklist_m: f64,
    /// Frontier cells within this distance of a target the robot could not get to are not
    /// chased again, m: the frontier it was sent to (the target is within `reach_m` of it),
    /// not the room around it, where the robot has not looked. At `blacklist_m`, one run on
    /// the explore test's house gave up twice where the controller stood still, and the
    /// two discs hid every frontier left: exploration ended at 23 % seen. (Doubling it for
    /// each further target given up from the same spot was tried: where the controller
    /// stood, 13 give-ups then hid every frontier of house_008 at 47 % seen.)
    pub give_up_m: f64,
    /// A new target is chosen among those up to this much further than the nearest, m…
    pub choice_m: f64,
    /// …each costing its distance plus this for every radian the robot must turn to face
    /// it, m/rad (a robot that keeps turning to the nearest frontier spends its time on
    /// the spot).
    pub turn_cost_m: f64,
    /// Ways prefer cells this far from everything not seen to be free, m: a cell at the
    /// footprint's limit costs [`EDGE_COST`] times one this clear, in between it falls
    /// linearly. The shortest way hugs every corner at exactly the footprint's limit, where
    /// the controller (which reads clearance to the cell's edge, and unseen cells as
    /// obstacles) finds no arc that keeps to it and stands still until it gives up.
    pub prefer_clear_m: f64,
    /// Before its first target the robot turns round where it starts (a plan to where it
    /// stands, whose look round the controller drives, as at every target): its camera sees
    /// 90° ahead, and a first target chosen from that one view is the nearest frontier in
    /// front of it, however much lies behind.
    pub look_round_first: bool,
    pub stop: StopRule,
}

/// How much more a step at the footprint's limit costs than one [clear
/// enough](ExploreConfig::prefer_clear_m).
pub const EDGE_COST: f32 = 8.0;

impl Default for ExploreConfig {
    fn default() -> Self {
        Self {
            robot_radius_m: navone_runtime::body::Body::default().radius_m,
            margin_m: 0.05,
            min_frontier_m: 0.4,
            reach_m: 0.5,
            blacklist_m: 1.5,
            give_up_m: 0.5,
            choice_m: 2.0,
            turn_cost_m: 0.5,
            prefer_clear_m: 0.45,
            look_round_first: true,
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
}

impl Explorer {
    pub fn new(cfg: ExploreConfig) -> Self {
        // No inflation: the map the ways are planned on has the footprint built in.
        let extractor = Extractor::new();
        Self {
            cfg,
            extractor,
            progress: Progress::new(cfg.blacklist_m, cfg.stop),
            target: None,
            finished: None,
        }
    }

    /// Targets reached so far.
    pub fn targets(&self) -> usize {
        self.progress.targets()
    }

    /// The robot cannot get to the last target: its frontier is blacklisted.
    pub fn unreachable(&mut self) {
        if let Some((at, _)) = self.target.take() {
            self.progress.give_up(at, self.cfg.give_up_m);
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
        let radius = (self.cfg.robot_radius_m + self.cfg.margin_m) / t.meters_per_pixel;
        let passable = footprint_fits(map, radius);
        let blacklist = self.progress.blacklist(&t, w, h, Some(map.occ.as_raw()));
        let grid = FrontierGrid {
            width: w,
            height: h,
            occ: map.occ.as_raw(),
            passable: &passable,
            blacklist: &blacklist,
            seen_only: true,
            see_frontier: true,
            min_frontier: (self.cfg.min_frontier_m / t.meters_per_pixel).ceil() as usize,
        };
        let cell_of = |x: f64, z: f64| {
            let p = t.world_to_pixel(x, z);
            let (r, c) = (p.row.clamp(0, h as i64 - 1), p.col.clamp(0, w as i64 - 1));
            r as usize * w + c as usize
        };
        let from = cell_of(start.position.x, start.position.z);
        let reach = (self.cfg.reach_m / t.meters_per_pixel).ceil() as i64;
        let kept = kept.map(|((x, z), before)| (cell_of(x, z), before));
        let cell_m = t.meters_per_pixel;
        let slack = (self.cfg.choice_m / cell_m).round() as usize;
        let cost = |i: usize, steps: usize| {
            let c = t.pixel_center_to_world(Pixel::new((i / w) as i64, (i % w) as i64));
            let (dx, dz) = (c.x - start.position.x, c.y - start.position.z);
            let turn = wrap_angle(yaw_of_direction(dx, dz) - start.yaw()).abs();
            steps as f64 * cell_m + self.cfg.turn_cost_m * turn
        };
        let Some(mut target) = grid.target_by(from, kept.map(|k| k.0), reach, slack, cost) else {
            return Ok(Step::Done(Done::NoFrontier));
        };
        if self.cfg.look_round_first && !self.progress.any_done() {
            // Where the robot started (kept through replans while it turns there).
            target = kept.map_or(from, |k| k.0);
        }
        // A kept target keeps the free area seen when it was chosen.
        let before = kept.filter(|k| k.0 == target).map_or(seen, |k| k.1);
        let mut goal = vec![0f32; w * h];
        goal[target] = 1.0;
        // The path belief is the clearance preference, so the extractor finds the shortest
        // way that keeps clear where it can, on the map with every cell the footprint does
        // not fit in made an obstacle (the way between waypoints keeps the robot's
        // clearance, not only the cells of the search).
        let maps = (self.clearance_belief(map), goal);
        let mut fitted = map.clone();
        for (v, fits) in fitted.occ.iter_mut().zip(&passable) {
            if !fits {
                *v = OCC_OBSTACLE;
            }
        }
        let plan = Plan::extract(
            &mut self.extractor,
            &fitted,
            maps,
            start,
            CostModel::Geometric,
            UnknownCells::Lethal,
        )?;
        let centre = t.pixel_center_to_world(Pixel::new((target / w) as i64, (target % w) as i64));
        self.target = Some(((centre.x, centre.y), before));
        Ok(Step::Goto(Box::new(plan)))
    }

    /// Per cell, a path belief in `(0, 1]` whose extraction cost `1 / (P + ε)` is
    /// [`EDGE_COST`] times higher at the footprint's limit than at
    /// [`ExploreConfig::prefer_clear_m`] from the nearest cell not seen to be free.
    fn clearance_belief(&self, map: &TopDownMap) -> Vec<f32> {
        let s = map.meta.meters_per_pixel;
        let limit = self.cfg.robot_radius_m + self.cfg.margin_m;
        let band = (self.cfg.prefer_clear_m - limit).max(s);
        // P at the limit, so that 1 / (P + ε) is EDGE_COST times 1 / (1 + ε).
        let edge = (1.0 + EPSILON) / EDGE_COST - EPSILON;
        clearance_cells(map, |v| v != OCC_FREE)
            .into_iter()
            .map(|d| {
                let k = ((d as f64 * s - limit) / band).clamp(0.0, 1.0) as f32;
                edge + (1.0 - edge) * k
            })
            .collect()
    }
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

    /// The default explorer but for the look round at the start: the tests of which target
    /// comes next.
    fn targets_only() -> ExploreConfig {
        ExploreConfig {
            look_round_first: false,
            ..Default::default()
        }
    }

    fn plan_of(step: Step) -> Box<Plan> {
        match step {
            Step::Goto(plan) => plan,
            Step::Done(d) => panic!("done ({d:?}) with a frontier left"),
        }
    }

    #[test]
    fn the_first_plan_goes_through_the_door_to_the_unseen_room() {
        let m = map(&SEEN_ONE_ROOM, 10);
        let mut ex = Explorer::new(targets_only());
        let start = Pose::from_yaw(1.0, 0.0, 1.0, 0.0);
        let plan = plan_of(ex.next(&m, &start).unwrap());
        let goal = plan.goal;
        // Within reach (0.5 m) of the frontier, the door's far edge (x = 3.0 m, z 1.5 to
        // 2 m), on the near side.
        assert!(
            (2.4..=3.0).contains(&goal[0]) && (1.4..=2.1).contains(&goal[2]),
            "{goal:?}"
        );
        // The footprint keeps clear of every obstacle all along the way, between the
        // waypoints too (what the controller checks before it drives).
        for s in plan.waypoints.windows(2) {
            for i in 0..=20 {
                let f = i as f64 / 20.0;
                let (x, z) = (
                    s[0][0] + f * (s[1][0] - s[0][0]),
                    s[0][2] + f * (s[1][2] - s[0][2]),
                );
                assert!(
                    !navone_runtime::map::footprint_collides(&m, x, z, 0.18),
                    "the footprint touches an obstacle at ({x:.2}, {z:.2})"
                );
            }
        }
    }

    #[test]
    fn the_robot_first_looks_round_where_it_starts_then_goes_for_the_door() {
        let m = map(&SEEN_ONE_ROOM, 10);
        let mut ex = Explorer::new(ExploreConfig::default());
        let start = Pose::from_yaw(1.0, 0.0, 1.0, 0.0);
        let here = |p: &Plan| (p.goal[0] - 1.0).hypot(p.goal[2] - 1.0);
        let look = plan_of(ex.next(&m, &start).unwrap());
        assert!(here(&look) < 0.05, "first plan to {:?}", look.goal);
        // A new map while it turns: the same spot, from where the robot has got to.
        let turned = Pose::from_yaw(1.02, 0.0, 1.01, 2.0);
        let again = plan_of(ex.replan(&m, &turned).unwrap());
        assert!(here(&again) < 0.05, "replanned to {:?}", again.goal);
        // Looked round: the door, as without the look.
        let door = plan_of(ex.next(&m, &turned).unwrap());
        assert!((2.4..=3.0).contains(&door.goal[0]), "{:?}", door.goal);
        assert_eq!(ex.targets(), 1, "the look round counts as a visit");
        // A house with nothing left to see needs no look round.
        let seen = map(
            &["###########", "#....#....#", "#.........#", "###########"],
            10,
        );
        let mut ex = Explorer::new(ExploreConfig::default());
        assert!(matches!(
            ex.next(&seen, &start).unwrap(),
            Step::Done(Done::NoFrontier)
        ));
    }

    #[test]
    fn an_unreachable_target_is_given_up_and_a_fully_seen_house_is_done() {
        let m = map(&SEEN_ONE_ROOM, 10);
        let mut ex = Explorer::new(targets_only());
        let start = Pose::from_yaw(1.0, 0.0, 1.0, 0.0);
        let first = plan_of(ex.next(&m, &start).unwrap()).goal;
        ex.unreachable();
        // The door's frontier is blacklisted; nothing else borders unseen space.
        assert!(
            matches!(ex.next(&m, &start).unwrap(), Step::Done(Done::NoFrontier)),
            "after {first:?}"
        );
        let seen = map(
            &["###########", "#....#....#", "#.........#", "###########"],
            10,
        );
        let mut ex = Explorer::new(targets_only());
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

    #[test]
    fn giving_up_drops_that_frontier_not_the_next_one_along_the_wall() {
        // A room with two openings 1 m apart in its right wall, both unseen beyond.
        let m = map(
            &[
                "###########",
                "#.........?",
                "#........##",
                "#........##",
                "#.........?",
                "###########",
            ],
            10,
        );
        let mut ex = Explorer::new(targets_only());
        let start = Pose::from_yaw(1.0, 0.0, 1.5, 0.0);
        let first = plan_of(ex.next(&m, &start).unwrap()).goal;
        ex.unreachable();
        let second = plan_of(ex.next(&m, &start).unwrap()).goal;
        // One opening each (z 0.5-1 m and 2-2.5 m).
        assert!(
            (first[2] - second[2]).abs() > 1.0,
            "{first:?} then {second:?}"
        );
        ex.unreachable();
        assert!(matches!(
            ex.next(&m, &start).unwrap(),
            Step::Done(Done::NoFrontier)
        ));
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

    /// The cells of `map` under the points of `way` (world waypoints), sampled every half
    /// cell along each segment.
    fn cells_along(map: &TopDownMap, way: &[[f64; 3]]) -> Vec<Pixel> {
        let t = map.transform();
        let step = t.meters_per_pixel / 2.0;
        way.windows(2)
            .flat_map(|s| {
                let (a, b) = (s[0], s[1]);
                let n = ((b[0] - a[0]).hypot(b[2] - a[2]) / step).ceil().max(1.0) as usize;
                (0..=n).map(move |i| {
                    let f = i as f64 / n as f64;
                    t.world_to_pixel(a[0] + f * (b[0] - a[0]), a[2] + f * (b[2] - a[2]))
                })
            })
            .collect()
    }

    /// The points along `way` on cells `map` has not seen.
    fn unseen_on(map: &TopDownMap, way: &[[f64; 3]]) -> usize {
        cells_along(map, way)
            .into_iter()
            .filter(|&p| !map.is_observed(p))
            .count()
    }

    #[test]
    fn the_way_keeps_to_seen_floor_and_a_door_hidden_from_the_camera_is_no_way() {
        let m = map(&CURTAIN, 10);
        let mut ex = Explorer::new(targets_only());
        let start = Pose::from_yaw(1.0, 0.0, 1.75, 0.0);
        // Targets beside the hidden door, each given up; never one beyond it, nor a way
        // through unseen cells; then nothing is left.
        for _ in 0..10 {
            match ex.next(&m, &start).unwrap() {
                Step::Goto(plan) => {
                    assert!(
                        plan.goal[0] < 2.5,
                        "a target beyond the door: {:?}",
                        plan.goal
                    );
                    assert_eq!(unseen_on(&m, &plan.waypoints), 0, "{:?}", plan.waypoints);
                    ex.unreachable();
                }
                Step::Done(done) => {
                    assert_eq!(done, Done::NoFrontier);
                    return;
                }
            }
        }
        panic!("still exploring after 10 targets given up");
    }

    /// The least distance (m) from a point along `way` to the centre of a cell `map` has
    /// not seen to be free.
    fn least_clearance(map: &TopDownMap, way: &[[f64; 3]]) -> f64 {
        let clear = clearance_cells(map, |v| v != OCC_FREE);
        cells_along(map, way)
            .into_iter()
            .map(|p| {
                let i = p.row as usize * map.width() as usize + p.col as usize;
                clear[i] as f64 * map.meta.meters_per_pixel
            })
            .fold(f64::INFINITY, f64::min)
    }

    #[test]
    fn the_way_keeps_clear_of_corners_where_the_room_allows() {
        // A 3 m wide room, unseen beyond its far end (x = 6.5 m), with a 1 m box in the
        // middle between the robot and the frontier: the shortest way grazes the box's
        // corners at the footprint's limit, 1 m of floor lies on either side of it.
        let m = map(
            &[
                "##############",
                "#............?",
                "#............?",
                "#...##.......?",
                "#...##.......?",
                "#............?",
                "#............?",
                "##############",
            ],
            10,
        );
        let start = Pose::from_yaw(1.25, 0.0, 2.0, -std::f64::consts::FRAC_PI_2);
        let way = |prefer_clear_m| {
            let cfg = ExploreConfig {
                prefer_clear_m,
                ..targets_only()
            };
            plan_of(Explorer::new(cfg).next(&m, &start).unwrap()).waypoints
        };
        let kept = least_clearance(&m, &way(ExploreConfig::default().prefer_clear_m));
        assert!(kept >= 0.4, "the way passes {kept:.2} m from something");
        // Without the preference the way is the shortest, at the limit (0.23 m).
        let grazing = least_clearance(&m, &way(0.23));
        assert!(grazing < 0.3, "the shortest way keeps {grazing:.2} m");
    }

    #[test]
    fn a_replan_on_a_changed_map_is_no_visit() {
        let m = map(&SEEN_ONE_ROOM, 10);
        let mut ex = Explorer::new(targets_only());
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
        // Frontiers of any length: the footprint alone decides.
        let wide = ExploreConfig {
            min_frontier_m: 0.0,
            ..targets_only()
        };
        let mut ex = Explorer::new(wide);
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
            margin_m: 0.0,
            ..wide
        };
        let step = Explorer::new(narrow).next(&m, &start).unwrap();
        assert!(plan_of(step).goal[0] > 2.5);
    }
}
