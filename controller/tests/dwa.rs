//! The DWA controller on hand-made maps: what a robot relies on it for.

use image::{GrayImage, Luma, Rgb, RgbImage};
use navone_controller::follow::drive;
use navone_controller::{BlockReason, ControllerConfig, Dwa, Status, StopReason};
use navone_runtime::body::Body;
use navone_runtime::map::{OCC_OBSTACLE, OCC_UNKNOWN};
use navone_runtime::unicycle::UnicycleState;
use navone_runtime::{MapMeta, Pose, TopDownMap};
use std::f64::consts::{FRAC_PI_2, PI};

/// A map of `w`×`h` cells of 0.05 m whose cell (row, col) is free when `free(r, c)`.
fn map(w: u32, h: u32, free: impl Fn(u32, u32) -> bool) -> TopDownMap {
    let sem = GrayImage::from_fn(w, h, |x, y| Luma([if free(y, x) { 2 } else { 1 }]));
    let occ = TopDownMap::occupancy_from_semantics(&sem);
    let rgb = RgbImage::from_pixel(w, h, Rgb([128, 128, 128]));
    let meta = MapMeta::at_origin(w, h, 0.05);
    TopDownMap::new(meta, rgb, sem, occ).unwrap()
}

fn shipped() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/controller.ron")
}

/// The shipped controller config with `profile`'s changes, for the shipped body.
fn cfg_profile(profile: Option<&str>) -> ControllerConfig {
    ControllerConfig::load(&shipped(), profile, &Body::default()).unwrap()
}

fn cfg() -> ControllerConfig {
    cfg_profile(None)
}

fn facing(x: f64, z: f64, yaw: f64) -> Pose {
    Pose::from_yaw(x, 0.0, z, yaw)
}

/// A corridor 1 m wide (rows 10..30) and 10 m long.
fn corridor() -> TopDownMap {
    map(200, 40, |r, c| {
        (10..30).contains(&r) && (2..198).contains(&c)
    })
}

/// Drives `m` (a [`corridor`]) along +X (yaw −90°), 0.5 m to 9.5 m.
fn along_the_corridor(m: &TopDownMap) -> navone_controller::follow::Drive {
    let plan = [[0.5, 0.0, 1.0], [9.5, 0.0, 1.0]];
    let start = facing(0.5, 1.0, -FRAC_PI_2);
    drive(&mut Dwa::new(cfg()), m, &plan, &start)
}

/// Drives `m` along +X (yaw −90°) from `(x, z)`, where the robot starts inside its
/// footprint's clearance, to `to_x`; it must get there touching nothing.
fn drive_from_inside(
    m: &TopDownMap,
    c: ControllerConfig,
    (x, z): (f64, f64),
    to_x: f64,
) -> navone_controller::follow::Drive {
    let field = navone_controller::field::ObstacleField::new(m);
    let here = field.clearance(x, z) - c.radius;
    assert!(
        here < 0.0,
        "the robot starts inside its clearance: {here:.3}"
    );
    let plan = [[x, 0.0, z], [to_x, 0.0, z]];
    let d = drive(&mut Dwa::new(c), m, &plan, &facing(x, z, -FRAC_PI_2));
    assert!(d.reached, "{:?} at {:?}", d.status, d.trajectory.last());
    assert_eq!(d.collision_steps, 0);
    d
}

#[test]
fn straight_corridor() {
    let m = corridor();
    let d = along_the_corridor(&m);
    assert!(d.reached, "{:?}", d.status);
    assert_eq!(d.collision_steps, 0);
    assert!(d.time_ratio < 1.3, "time ratio {}", d.time_ratio);
    assert!(d.final_goal_distance < cfg().goal_tolerance);
}

/// Two rooms split by a wall along row 60 with a 0.8 m door at columns 40..56.
fn two_rooms() -> TopDownMap {
    map(120, 120, |r, c| {
        let border = r < 2 || c < 2 || r >= 118 || c >= 118;
        let wall = (58..62).contains(&r) && !(40..56).contains(&c);
        !border && !wall
    })
}

#[test]
fn ninety_degree_turn_through_a_door() {
    let m = two_rooms();
    // From the top left of the upper room along +X, turn 90° down through the door, on down:
    // once through its middle (x = 2.4), once along a plan that hugs its left jamb
    // (x = 2.15, closer than the radius), which the robot must not follow into the wall.
    for x in [2.4, 2.15] {
        let plan = [[0.5, 0.0, 0.6], [x, 0.0, 0.6], [x, 0.0, 3.0], [x, 0.0, 5.0]];
        let d = drive(
            &mut Dwa::new(cfg()),
            &m,
            &plan,
            &facing(0.5, 0.6, -FRAC_PI_2),
        );
        assert!(
            d.reached,
            "plan at x = {x}: {:?} {:.2} m from the goal",
            d.status, d.final_goal_distance
        );
        assert_eq!(d.collision_steps, 0);
        assert_clears_the_door(&d.trajectory, cfg().radius);
    }
}

/// A plan that comes at a door diagonally and runs through it 0.16 m from the left jamb,
/// closer than the footprint's 0.18 m (as a planner's path on a coarse grid does), the
/// robot starting at rest 0.35 m from the wall: followed as sent, every arc that turns
/// into the door either touches the jamb or leaves the plan, and the robot gives up
/// (`no_progress`); followed bent clear of the jamb, it drives through.
#[test]
fn a_plan_that_cuts_round_a_door_frame_is_followed_clear_of_it() {
    let m = two_rooms();
    let plan = [[1.2, 0.0, 2.55], [2.16, 0.0, 2.9], [2.16, 0.0, 4.5]];
    // Facing along the first leg: forward (-sin yaw, -cos yaw) ∥ (0.96, 0.35).
    let heading = f64::atan2(-0.96, -0.35);
    for push in [0.0, cfg().plan_push] {
        let c = ControllerConfig {
            plan_push: push,
            ..cfg()
        };
        let d = drive(&mut Dwa::new(c), &m, &plan, &facing(1.2, 2.55, heading));
        if push == 0.0 {
            assert!(!d.reached, "reached along the plan as sent");
            assert_eq!(d.status, Status::Blocked(BlockReason::NoProgress));
            continue;
        }
        assert!(
            d.reached,
            "{:?} {:.2} m from the goal",
            d.status, d.final_goal_distance
        );
        assert_eq!(d.collision_steps, 0);
        assert_clears_the_door(&d.trajectory, c.radius);
    }
}

/// Measured from the geometry, not by the check `drive` counts with: wherever the robot is
/// level with the wall (z in [2.9, 3.1], within its radius) its footprint lies inside the
/// door's x ∈ [2.0, 2.8], and it did go through.
fn assert_clears_the_door(trajectory: &[[f64; 2]], r: f64) {
    let in_wall: Vec<&[f64; 2]> = trajectory
        .iter()
        .filter(|p| (2.9 - r..=3.1 + r).contains(&p[1]))
        .collect();
    assert!(!in_wall.is_empty(), "the robot never reached the door");
    for p in in_wall {
        let dz = if p[1] < 2.9 {
            2.9 - p[1]
        } else {
            (p[1] - 3.1).max(0.0)
        };
        // Within the radius of the wall band, the footprint clears the jambs' corners.
        let reach = (r * r - dz * dz).max(0.0).sqrt();
        assert!(
            p[0] - reach >= 2.0 && p[0] + reach <= 2.8,
            "footprint at ({:.3}, {:.3}) overlaps a jamb",
            p[0],
            p[1]
        );
    }
}

#[test]
fn dead_end_ends_blocked_without_touching_the_wall() {
    let m = two_rooms();
    // Straight down into the wall, away from the door.
    let plan = [[4.5, 0.0, 1.0], [4.5, 0.0, 5.0]];
    let d = drive(&mut Dwa::new(cfg()), &m, &plan, &facing(4.5, 1.0, PI));
    assert!(matches!(d.status, Status::Blocked(_)), "{:?}", d.status);
    assert_eq!(d.collision_steps, 0);
    let last = d.trajectory.last().unwrap();
    assert!(last[1] < 2.9 - 0.18 + 0.01, "stopped at z = {}", last[1]);
}

#[test]
fn never_drives_into_space_nothing_has_observed() {
    // The corridor of `straight_corridor`, unobserved from x = 5 m on (a live map's edge),
    // with a plan through it (an explorer's plan may cross unknown space).
    let mut m = corridor();
    for r in 10..30 {
        for c in 100..198 {
            m.occ.put_pixel(c, r, Luma([OCC_UNKNOWN]));
        }
    }
    let d = along_the_corridor(&m);
    assert!(matches!(d.status, Status::Blocked(_)), "{:?}", d.status);
    // `collision_steps` counts every step whose footprint overlaps a cell not free.
    assert_eq!(d.collision_steps, 0);
    let furthest = d.trajectory.iter().map(|p| p[0]).fold(f64::MIN, f64::max);
    assert!(
        furthest <= 5.0 - cfg().radius + 1e-6,
        "drove to x = {furthest}"
    );
    assert!(
        furthest > 3.5,
        "stopped at x = {furthest}, far from the unknown edge"
    );
}

#[test]
fn starting_backwards_turns_in_place_first() {
    let m = map(200, 40, |r, c| {
        (4..36).contains(&r) && (2..198).contains(&c)
    });
    let plan = [[2.0, 0.0, 1.0], [8.0, 0.0, 1.0]];
    let mut dwa = Dwa::new(cfg());
    // Facing −X while the plan runs along +X.
    let start = facing(2.0, 1.0, FRAC_PI_2);
    dwa.set_map(&m);
    dwa.set_plan(&plan, 0.0);
    dwa.update_pose(UnicycleState::from_pose(&start), 0.0);
    let first = dwa.step(0.0);
    assert_eq!(first.status, Status::Rotating);
    assert_eq!(first.cmd.v, 0.0);
    let d = drive(&mut Dwa::new(cfg()), &m, &plan, &start);
    assert!(d.reached && d.collision_steps == 0, "{:?}", d.status);
    // It turned on the spot: the first metre of driving stays near the start.
    assert!(d
        .trajectory
        .iter()
        .take(20)
        .all(|p| (p[0] - 2.0).hypot(p[1] - 1.0) < 0.1));
}

#[test]
fn stale_inputs_and_missing_map_stop_the_robot() {
    let m = two_rooms();
    let plan = [[1.0, 0.0, 1.0], [4.0, 0.0, 1.0]];
    let pose = UnicycleState {
        x: 1.0,
        z: 1.0,
        yaw: -FRAC_PI_2,
    };
    let mut dwa = Dwa::new(cfg());
    dwa.set_plan(&plan, 0.0);
    dwa.update_pose(pose, 0.0);
    let out = dwa.step(0.0);
    assert_eq!(out.status, Status::Stopped(StopReason::NoMap));
    dwa.set_map(&m);
    let moving = dwa.step(0.1);
    assert_eq!(moving.status, Status::Following);
    // The pose stops coming: 0.6 s later the robot is commanded to stand still.
    let out = dwa.step(0.6);
    assert_eq!(out.status, Status::Stopped(StopReason::StalePose));
    assert_eq!((out.cmd.v, out.cmd.w), (0.0, 0.0));
    // Poses come again but the plan does not.
    dwa.update_pose(pose, 0.7);
    let out = dwa.step(0.7);
    assert_eq!(out.status, Status::Stopped(StopReason::StalePlan));
    assert_eq!((out.cmd.v, out.cmd.w), (0.0, 0.0));
    dwa.touch_plan(0.7);
    assert_eq!(dwa.step(0.7).status, Status::Following);
    let mut fresh = Dwa::new(cfg());
    fresh.set_map(&m);
    fresh.update_pose(pose, 0.0);
    assert_eq!(fresh.step(0.0).status, Status::Stopped(StopReason::NoPlan));
}

#[test]
fn bad_config_is_refused_with_file_line_and_field() {
    let dir = tempfile::tempdir().unwrap();
    let good = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/controller.ron"),
    )
    .unwrap();
    let p = dir.path().join("c.ron");
    std::fs::write(
        &p,
        good.replace("    lookahead: 0.6,", "    look_ahead: 0.6,"),
    )
    .unwrap();
    let e = ControllerConfig::load(&p, None, &Body::default())
        .unwrap_err()
        .to_string();
    let line = good.lines().position(|l| l.contains("lookahead")).unwrap() + 1;
    assert!(
        e.contains(&format!("c.ron:{line}:")) && e.contains("look_ahead"),
        "{e}"
    );
    std::fs::write(&p, good.replace("v_max: 0.5", "v_max: -0.5")).unwrap();
    let e = ControllerConfig::load(&p, None, &Body::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("c.ron") && e.contains("v_max is -0.5"), "{e}");
    std::fs::write(
        &p,
        good.replace("w_max: Some(2.5)", "w_max: Some(2.5), v_mx: Some(1.0)"),
    )
    .unwrap();
    let e = ControllerConfig::load(&p, None, &Body::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("c.ron:") && e.contains("v_mx"), "{e}");
}

/// A profile changes what it names and nothing else; the footprint is the body's; a
/// profile or file faster than the body may be commanded, or an unknown profile, is refused.
#[test]
fn profiles_and_the_body_shape_the_settings() {
    let base = cfg();
    let explore = cfg_profile(Some("explore"));
    assert_eq!((base.w_max, explore.w_max), (1.5, 2.5));
    assert_eq!(
        (base.look_around_deg, explore.look_around_deg),
        (360.0, 270.0)
    );
    let same = ControllerConfig {
        w_max: base.w_max,
        acc_ang: base.acc_ang,
        look_around_w: base.look_around_w,
        look_around_deg: base.look_around_deg,
        ..explore
    };
    assert_eq!(same, base, "the explore profile changed more than it names");
    let small = Body {
        radius_m: 0.1,
        max_w: 2.0,
        ..Body::default()
    };
    assert_eq!(
        ControllerConfig::load(&shipped(), None, &small)
            .unwrap()
            .radius,
        0.1
    );
    let e = ControllerConfig::load(&shipped(), Some("explore"), &small)
        .unwrap_err()
        .to_string();
    assert!(e.contains("w_max is 2.5") && e.contains("at most 2"), "{e}");
    let e = ControllerConfig::load(&shipped(), Some("fast"), &Body::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("\"fast\"") && e.contains("explore"), "{e}");
}

/// At the end of an exploration plan the robot turns on the spot as far as configured (a
/// full circle, or less for a camera whose view covers the rest) and only then reports
/// `reached`; at the end of any other plan it reports `reached` at once.
#[test]
fn at_an_exploration_target_it_turns_round_before_it_reports_reached() {
    let m = corridor();
    let plan = [[0.5, 0.0, 1.0], [2.0, 0.0, 1.0]];
    for look_deg in [None, Some(360.0), Some(270.0)] {
        let c = ControllerConfig {
            look_around_deg: look_deg.unwrap_or(360.0),
            ..cfg()
        };
        let period = 1.0 / c.rate_hz;
        let look = look_deg.is_some();
        let mut dwa = Dwa::new(c);
        dwa.set_map(&m);
        dwa.set_plan(&plan, 0.0);
        if look {
            dwa.look_around_at_goal();
        }
        let mut s = UnicycleState {
            x: 0.5,
            z: 1.0,
            yaw: -FRAC_PI_2,
        };
        let (mut t, mut turned, mut moved) = (0.0, 0.0, 0.0);
        loop {
            dwa.update_pose(s, t);
            dwa.touch_plan(t);
            let out = dwa.step(t);
            if out.status == Status::Reached {
                break;
            }
            assert!(t < 30.0, "not reached within 30 s: {:?}", out.status);
            let next = s.step(out.cmd.v, out.cmd.w, period);
            if (2.0 - s.x).hypot(1.0 - s.z) < c.goal_tolerance {
                turned += navone_runtime::geometry::wrap_angle(next.yaw - s.yaw).abs();
                moved += (next.x - s.x).hypot(next.z - s.z);
            }
            (s, t) = (next, t + period);
        }
        if let Some(deg) = look_deg {
            let full = f64::to_radians(deg);
            assert!(
                turned >= full,
                "turned {turned:.2} rad at the goal, not {deg}°"
            );
            assert!(
                turned < full + 0.3,
                "turned {turned:.2} rad at the goal, not {deg}°"
            );
        } else {
            assert!(turned < 0.3, "turned {turned:.2} rad at a plain goal");
        }
        assert!(moved < 0.2, "moved {moved:.2} m about the goal");
        if look {
            // A new way to the same target (the map grew) does not turn round again.
            dwa.renew_plan(&plan, t);
            dwa.update_pose(s, t);
            assert_eq!(dwa.step(t).status, Status::Reached);
        }
    }
}

/// A robot that cannot move is found blocked even when its plan is renewed (to the same
/// goal) more often than the blocked time.
#[test]
fn renewing_a_plan_does_not_hide_a_robot_that_cannot_move() {
    let m = corridor();
    let c = cfg();
    // The goal lies beyond the corridor's end wall: nothing admissible gets the robot there.
    let plan = [[9.6, 0.0, 1.0], [12.0, 0.0, 1.0]];
    let mut dwa = Dwa::new(c);
    dwa.set_map(&m);
    dwa.set_plan(&plan, 0.0);
    let s = UnicycleState {
        x: 9.6,
        z: 1.0,
        yaw: -FRAC_PI_2,
    };
    let mut t = 0.0;
    let status = loop {
        if t > 0.0 && (t * 10.0_f64).round() as i64 % 20 == 0 {
            dwa.renew_plan(&plan, t);
        }
        dwa.update_pose(s, t);
        dwa.touch_plan(t);
        let out = dwa.step(t);
        if matches!(out.status, Status::Blocked(_)) || t > 3.0 * c.blocked_time {
            break out.status;
        }
        t += 1.0 / c.rate_hz;
    };
    assert_eq!(
        status,
        Status::Blocked(BlockReason::NoProgress),
        "after {t:.1} s"
    );
    assert!(t >= c.blocked_time, "blocked after {t:.1} s");
}

/// A robot whose map grew an obstacle beside it, inside its footprint's clearance, with its
/// plan running on past that obstacle (as in a live exploration, where the robot stood 100 s
/// facing its way and gave up 20 targets): it drives out, clear of the obstacle, and on.
#[test]
fn a_robot_inside_its_clearance_drives_out_and_on() {
    // The corridor with one obstacle cell at x 1.10–1.15, z 0.65–0.70, in front of the
    // robot and to its right.
    let m = map(200, 40, |r, c| {
        (10..30).contains(&r) && (2..198).contains(&c) && (r, c) != (13, 22)
    });
    drive_from_inside(&m, cfg(), (1.0, 0.86), 4.0);
}

/// An obstacle that turns up in the map just ahead of a robot at speed (a live map's new
/// cells) leaves it no admissible arc at the speeds it can reach this period: it brakes
/// straight and says so, and is `blocked` only once it could stop and still finds no way
/// (an explorer gives its target up on `blocked`: on the first such period, one exploration
/// gave up the target beside a bedroom's door and never saw the room). It stops short of
/// the obstacle.
#[test]
fn an_obstacle_turning_up_ahead_at_speed_is_braked_for_not_blocked() {
    let c = cfg();
    let open = corridor();
    // A box across the corridor at x = 3.0–3.2 m.
    let mut closed = corridor();
    for r in 10..30 {
        for col in 60..64 {
            closed.occ.put_pixel(col, r, Luma([OCC_OBSTACLE]));
        }
    }
    let plan = [[0.5, 0.0, 1.0], [9.5, 0.0, 1.0]];
    let mut dwa = Dwa::new(c);
    dwa.set_map(&open);
    dwa.set_plan(&plan, 0.0);
    let mut s = UnicycleState::from_pose(&facing(0.5, 1.0, -FRAC_PI_2));
    let period = 1.0 / c.rate_hz;
    let (mut t, mut v, mut speed_when_seen) = (0.0, 0.0, None);
    let mut braked = 0;
    let status = loop {
        // The box is seen with the footprint's front 0.14 m from it: braking from
        // `v_max` takes 0.11 m, more than the arcs' conservative reading of the clearance
        // leaves, so no arc at the speeds within reach is admissible.
        if speed_when_seen.is_none() && s.x + c.radius >= 3.0 - 0.14 {
            dwa.set_map(&closed);
            speed_when_seen = Some(v);
        }
        dwa.update_pose(s, t);
        dwa.touch_plan(t);
        let out = dwa.step(t);
        if let Status::Blocked(_) = out.status {
            assert!(
                v <= c.acc_lin * period + 1e-9,
                "{:?} at {v:.2} m/s, x = {:.3}",
                out.status,
                s.x
            );
            break out.status;
        }
        assert!(t < 3.0 * c.blocked_time, "never blocked: {:?}", out.status);
        if out.status == Status::Braking {
            assert!(out.cmd.v < v && out.cmd.w == 0.0, "{:?} at {v:.2}", out.cmd);
            braked += 1;
        }
        s = s.step(out.cmd.v, out.cmd.w, period);
        v = out.cmd.v;
        assert!(
            !navone_runtime::map::footprint_collides(&closed, s.x, s.z, c.radius),
            "touched the box at x = {:.3}",
            s.x
        );
        t += period;
    };
    let seen = speed_when_seen.expect("the box never turned up");
    assert!(seen >= 0.9 * c.v_max, "the box turned up at {seen:.2} m/s");
    assert!(
        braked > 0,
        "no arc was ever inadmissible: the test's box is too far"
    );
    assert!(s.x + c.radius < 3.0, "stopped at x = {:.3}", s.x);
    println!(
        "{status:?} after {t:.2} s at x = {:.3}, {braked} periods braking",
        s.x
    );
}

/// A robot that a map update left inside its footprint's clearance beside a long wall, its
/// way running on along that wall at the same depth (a live exploration: the robot, braking
/// from speed for a wall that came into the map, slid along it inside its padding for 3 s
/// and touched the true house): it gets out before it goes on and never goes deeper in.
#[test]
fn a_robot_inside_its_clearance_beside_a_wall_gets_out_before_it_drives_along() {
    let m = corridor();
    let c = cfg();
    let field = navone_controller::field::ObstacleField::new(&m);
    let depth = |p: [f64; 2]| field.clearance(p[0], p[1]) - c.radius;
    // 0.19 m from the wall along z = 0.5, 1 cm clear of it (the field reads a lower bound).
    let (x, z) = (1.0, 0.69);
    let here = depth([x, z]);
    assert!(here < -0.01, "a centimetre or more inside: {here:.3}");
    // Followed as sent, not bent clear of the wall: the escape alone has it out.
    let c = ControllerConfig {
        plan_push: 0.0,
        ..c
    };
    let d = drive_from_inside(&m, c, (x, z), 8.0);
    let deepest = d
        .trajectory
        .iter()
        .map(|&p| depth(p))
        .fold(f64::INFINITY, f64::min);
    assert!(
        deepest >= here - 1e-3,
        "went deeper: {deepest:.4} from {here:.4}"
    );
    // Out within 0.6 m along (0.39 m with the escape's deadline; 2.1 m with `escape_s` 0,
    // taking the best arc that ends any clearer).
    let out_at = d.trajectory.iter().position(|&p| depth(p) >= 0.0);
    let along = out_at.map(|i| d.trajectory[i][0] - x);
    assert!(
        along.is_some_and(|a| a < 0.6),
        "out after {along:?} m along"
    );
}

/// A robot inside its footprint's clearance in a stretch narrower than the footprint and
/// the map's conservative reading (a live map's way into a narrow passage): no arc has it out
/// or any clearer soon, so it drives on no deeper along the stretch to where it widens,
/// rather than turning on the spot until `no_progress` (as it did before), and touches
/// nothing.
#[test]
fn a_robot_inside_its_clearance_in_a_narrow_stretch_drives_through() {
    // The corridor pinched to 0.4 m (rows 16..24) over x 1.0–3.0 m.
    let m = map(200, 40, |r, c| {
        let pinch = (20..60).contains(&c);
        let rows = if pinch { 16..24 } else { 10..30 };
        rows.contains(&r) && (2..198).contains(&c)
    });
    drive_from_inside(&m, cfg(), (1.2, 1.0), 5.0);
}

/// A robot at rest 0.1 m before a passage 0.5 m wide, narrower than its footprint and the
/// inflation (as a live map's way between a bed and a wardrobe): every arc it can reach from
/// rest gains a few centimetres along the plan and comes a few millimetres closer to the
/// passage's walls. Weighing that closeness in full at any speed, the controller kept it
/// there, `following` at zero speed, until it gave the plan up (`no_progress`, one
/// exploration stood 48 s and gave up every target); approached slowly, the closeness costs
/// in proportion to the speed, and it drives through without touching either wall.
#[test]
fn a_robot_at_rest_before_a_narrow_passage_drives_through_it() {
    let m = map(200, 40, |r, c| {
        let room = (10..30).contains(&r) && (2..20).contains(&c);
        let passage = (15..25).contains(&r) && (2..198).contains(&c);
        room || passage
    });
    let plan = [[0.9, 0.0, 1.0], [8.0, 0.0, 1.0]];
    let start = facing(0.9, 1.0, -FRAC_PI_2);
    let d = drive(&mut Dwa::new(cfg()), &m, &plan, &start);
    assert!(d.reached, "{:?} at {:?}", d.status, d.trajectory.last());
    assert_eq!(d.collision_steps, 0);
    // The same robot weighing closeness in full at every speed stays at the mouth.
    let mut full = cfg();
    full.obstacle_full_speed = 0.0;
    let d = drive(&mut Dwa::new(full), &m, &plan, &start);
    assert_eq!(d.status, Status::Blocked(BlockReason::NoProgress));
    let last = d.trajectory.last().unwrap();
    assert!((last[0] - 0.9).abs() < 0.05, "{last:?}");
}

/// A 4 m room with a 0.4 m × 0.5 m block at x 1.5–1.9, z 2.25–2.75.
fn room_with_a_block() -> TopDownMap {
    map(80, 80, |r, c| {
        let border = r < 2 || c < 2 || r >= 78 || c >= 78;
        let block = (45..55).contains(&r) && (30..38).contains(&c);
        !(border || block)
    })
}

/// The explore controller padded as while exploring (0.05 m).
fn padded_explore_cfg() -> ControllerConfig {
    let mut c = cfg_profile(Some("explore"));
    c.radius += 0.05;
    c
}

/// A robot at rest clear of its footprint but inside the inflation band of a cupboard's
/// corner ahead and to its left, facing along a way that leaves the corner behind it to the
/// right and then turns round it (an exploration's way, as the recording of a run that
/// stood there 7 s at a time and gave up 31 targets had it: the explore controller padded to
/// 0.23 m; the way passes the corner 3 mm inside that footprint, as the controller reads the
/// map): bent clear of the corner, the plan must still start along the robot's way. Bent all
/// but its first point, its first leg turned 50° to the right, every arc forward ended off
/// it, and the robot turned on the spot until `no_progress`; followed as sent, the robot
/// crept to the edge of its footprint and stood there.
#[test]
fn a_robot_at_rest_inside_a_corners_inflation_drives_off_along_its_way() {
    let (m, c) = (room_with_a_block(), padded_explore_cfg());
    let (x, z) = (2.007, 2.002);
    let field = navone_controller::field::ObstacleField::new(&m);
    let here = field.clearance(x, z) - c.radius;
    assert!(
        (0.0..c.inflation).contains(&here),
        "clear of the footprint, inside the inflation: {here:.3}"
    );
    let plan = [
        [x, 0.0, z],
        [2.318, 0.0, 2.373],
        [2.268, 0.0, 2.773],
        [1.768, 0.0, 3.223],
    ];
    // Facing 57° to the left of the first leg: forward (-sin yaw, -cos yaw) ∥ (-0.294, 0.956).
    let start = facing(x, z, f64::atan2(0.294, -0.956));
    let d = drive(&mut Dwa::new(c), &m, &plan, &start);
    assert!(d.reached, "{:?} at {:?}", d.status, d.trajectory.last());
    assert_eq!(d.collision_steps, 0);
}

/// A robot at rest at the edge of its footprint (as the controller reads the map) beside a
/// block's corner ahead and to its right, whose way bears off to the left and then runs on
/// past the corner (the explore run of house_008 in the batch of 2026-12-24 stood so 59 s,
/// giving up 13 targets: the corner 65° to the right of its heading, the way 23° to the
/// left). From rest the speeds within reach move it millimetres, and every arc that moves it
/// on also closes in, so is not admissible until it has turned further away than the turn
/// rates within reach take it; the critics preferred standing to turning on the spot. It
/// must turn away far enough to drive on, and get there touching nothing.
#[test]
fn a_robot_at_rest_at_its_footprints_edge_turns_clear_and_drives_on() {
    let (m, c) = (room_with_a_block(), padded_explore_cfg());
    // 0.28 m from the centre of the block's corner cell (1.525, 2.725), bearing 138°.
    let bearing = 138.0f64.to_radians();
    let (x, z) = (1.525 + 0.282 * bearing.cos(), 2.725 + 0.282 * bearing.sin());
    let field = navone_controller::field::ObstacleField::new(&m);
    let here = field.clearance(x, z) - c.radius;
    assert!(
        (0.0..0.005).contains(&here),
        "at the footprint's edge: {here:.4}"
    );
    // Heading 23° above +X; the way's first leg 46° above it, then along +X.
    let along = |deg: f64, d: f64| {
        let a = deg.to_radians();
        [x + d * a.cos(), z + d * a.sin()]
    };
    let first = along(46.0, 0.16);
    let plan = [
        [x, 0.0, z],
        [first[0], 0.0, first[1]],
        [first[0] + 1.4, 0.0, first[1] + 0.05],
        [3.6, 0.0, first[1] + 0.05],
    ];
    let heading = 23.3f64.to_radians();
    let start = facing(x, z, f64::atan2(-heading.cos(), -heading.sin()));
    let d = drive(&mut Dwa::new(c), &m, &plan, &start);
    assert!(d.reached, "{:?} at {:?}", d.status, d.trajectory.last());
    assert_eq!(d.collision_steps, 0);
}
