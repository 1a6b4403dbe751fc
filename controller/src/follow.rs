//! Offline driving: a kinematic unicycle (the same model the simulated robot uses) driven by
//! the controller at its rate along each episode's reference path, with collision checks of
//! the circular footprint against obstacle cells, time to goal and driven length.

use crate::config::ControllerConfig;
use crate::dwa::{Dwa, Status};
use image::{Rgb, RgbImage};
use navone_runtime::unicycle::UnicycleState;
use navone_runtime::{Episode, Pose, TopDownMap};
use serde::Serialize;

pub use navone_runtime::map::footprint_collides;

#[derive(Debug, Clone, Serialize)]
pub struct Drive {
    pub status: Status,
    pub reached: bool,
    /// Control steps whose footprint overlapped an obstacle cell.
    pub collision_steps: usize,
    pub time_s: f64,
    pub driven_m: f64,
    pub plan_m: f64,
    /// `time_s / (plan_m / v_max)`.
    pub time_ratio: f64,
    pub final_goal_distance: f64,
    /// Driven `(x, z)` positions, one per control step.
    #[serde(skip)]
    pub trajectory: Vec<[f64; 2]>,
}

/// Drives from `start` along `plan` on `map` until the controller reports reached or
/// blocked, or the time runs out (three times the plan at full speed plus 20 s).
pub fn drive(dwa: &mut Dwa, map: &TopDownMap, plan: &[[f64; 3]], start: &Pose) -> Drive {
    let cfg = *dwa.config();
    let period = 1.0 / cfg.rate_hz;
    dwa.set_map(map);
    dwa.set_plan(plan, 0.0);
    dwa.update_velocity(0.0, 0.0);
    let plan_m = navone_runtime::episode::path_length_xz(plan);
    let limit = 3.0 * plan_m / cfg.v_max + 20.0;
    let mut state = UnicycleState::from_pose(start);
    let mut t = 0.0;
    let (mut collision_steps, mut driven) = (0, 0.0);
    let mut trajectory = vec![[state.x, state.z]];
    let mut status = Status::Following;
    while t < limit {
        dwa.update_pose(state, t);
        dwa.touch_plan(t);
        let out = dwa.step(t);
        status = out.status;
        if matches!(
            status,
            Status::Reached
                | Status::Blocked(
                    crate::dwa::BlockReason::NoProgress | crate::dwa::BlockReason::Oscillation
                )
        ) {
            break;
        }
        let next = state.step(out.cmd.v, out.cmd.w, period);
        driven += (next.x - state.x).hypot(next.z - state.z);
        state = next;
        t += period;
        trajectory.push([state.x, state.z]);
        if footprint_collides(map, state.x, state.z, cfg.radius) {
            collision_steps += 1;
        }
    }
    let goal = plan.last().copied().unwrap_or([0.0; 3]);
    Drive {
        status,
        reached: status == Status::Reached,
        collision_steps,
        time_s: t,
        driven_m: driven,
        plan_m,
        time_ratio: if plan_m > 0.0 {
            t / (plan_m / cfg.v_max)
        } else {
            0.0
        },
        final_goal_distance: (goal[0] - state.x).hypot(goal[2] - state.z),
        trajectory,
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct EpisodeDrive {
    pub episode_id: String,
    pub scene_id: String,
    #[serde(flatten)]
    pub drive: Drive,
}

/// Drives every given episode's reference path.
pub fn drive_episodes<'a>(
    cfg: ControllerConfig,
    episodes: impl IntoIterator<Item = (&'a Episode, &'a TopDownMap)>,
    mut on_done: impl FnMut(&EpisodeDrive),
) -> Vec<EpisodeDrive> {
    let mut dwa = Dwa::new(cfg);
    let mut out = Vec::new();
    for (ep, map) in episodes {
        let start = ep.start_pose().unwrap_or_else(|| {
            Pose::from_yaw(ep.start_position[0], 0.0, ep.start_position[2], 0.0)
        });
        let d = EpisodeDrive {
            episode_id: ep.episode_id.to_string(),
            scene_id: ep.scene_id.clone(),
            drive: drive(&mut dwa, map, &ep.reference_path, &start),
        };
        on_done(&d);
        out.push(d);
    }
    out
}

/// Draws the map (faded), the plan (orange) and the driven trajectory (blue).
pub fn draw(map: &TopDownMap, plan: &[[f64; 3]], trajectory: &[[f64; 2]]) -> RgbImage {
    let scale = (800.0 / map.width().max(map.height()) as f64).max(1.0);
    let (w, h) = (
        (map.width() as f64 * scale) as u32,
        (map.height() as f64 * scale) as u32,
    );
    let mut img = RgbImage::from_fn(w, h, |x, y| {
        let (sx, sy) = ((x as f64 / scale) as u32, (y as f64 / scale) as u32);
        let p = map
            .rgb
            .get_pixel(sx.min(map.width() - 1), sy.min(map.height() - 1))
            .0;
        let free = map
            .occ
            .get_pixel(sx.min(map.width() - 1), sy.min(map.height() - 1))
            .0[0] as u32;
        Rgb(p.map(|c| ((c as u32 + 2 * free) / 3) as u8))
    });
    let t = map.transform();
    let to_img = |x: f64, z: f64| {
        let (r, c) = t.world_to_continuous(x, z);
        ((c * scale) as f32, (r * scale) as f32)
    };
    for s in plan.windows(2) {
        imageproc::drawing::draw_line_segment_mut(
            &mut img,
            to_img(s[0][0], s[0][2]),
            to_img(s[1][0], s[1][2]),
            Rgb([255, 120, 0]),
        );
    }
    for s in trajectory.windows(2) {
        imageproc::drawing::draw_line_segment_mut(
            &mut img,
            to_img(s[0][0], s[0][1]),
            to_img(s[1][0], s[1][1]),
            Rgb([20, 60, 230]),
        );
    }
    img
}

/// A 12 m × 8 m room with a row of boxes, for the step benchmark and the tests.
pub fn test_room() -> TopDownMap {
    use image::{GrayImage, Luma};
    let (w, h) = (240u32, 160u32);
    let sem = GrayImage::from_fn(w, h, |x, y| {
        let wall = x < 2 || y < 2 || x >= w - 2 || y >= h - 2;
        let boxed = (60..80).contains(&y) && (x / 30) % 2 == 1;
        Luma([if wall || boxed { 1 } else { 2 }])
    });
    let occ = TopDownMap::occupancy_from_semantics(&sem);
    let rgb = RgbImage::from_pixel(w, h, Rgb([200, 200, 200]));
    let meta = navone_runtime::MapMeta::at_origin(w, h, 0.05);
    TopDownMap::new(meta, rgb, sem, occ).expect("valid test room")
}

/// Times `steps` control steps along a plan in [`test_room`] and prints median and p99 with
/// the number of simulated poses per step and the time per pose.
pub fn bench(cfg: ControllerConfig, steps: usize) -> String {
    let map = test_room();
    // Along the room, through the gap between two boxes, and back along the other side.
    let plan = [
        [1.0, 0.0, 6.5],
        [3.75, 0.0, 6.5],
        [3.75, 0.0, 1.5],
        [11.0, 0.0, 1.5],
    ];
    let mut dwa = Dwa::new(cfg);
    dwa.set_map(&map);
    dwa.set_plan(&plan, 0.0);
    let mut state = UnicycleState {
        x: 1.0,
        z: 6.5,
        yaw: -std::f64::consts::FRAC_PI_2,
    };
    let period = 1.0 / cfg.rate_hz;
    let mut times = Vec::with_capacity(steps);
    let mut arcs = 0;
    let mut t = 0.0;
    for _ in 0..steps {
        dwa.update_pose(state, t);
        dwa.touch_plan(t);
        let t0 = std::time::Instant::now();
        let out = dwa.step(t);
        let ms = t0.elapsed().as_secs_f64() * 1e3;
        // Only steps that searched the window count (not turning in place, not at the goal).
        if out.arcs > 0 {
            times.push(ms);
            arcs = arcs.max(out.arcs);
        }
        if out.status == Status::Reached {
            dwa.set_plan(&plan, t);
            state = UnicycleState {
                x: 1.0,
                z: 6.5,
                yaw: -std::f64::consts::FRAC_PI_2,
            };
        } else {
            state = state.step(out.cmd.v, out.cmd.w, period);
        }
        t += period;
    }
    if times.is_empty() {
        return "no control step searched the window\n".to_owned();
    }
    times.sort_by(f64::total_cmp);
    let q = |p: f64| times[((p * times.len() as f64) as usize).min(times.len() - 1)];
    let poses = arcs * (cfg.sim_time / cfg.dt).round() as usize;
    format!(
        "control step over {} searching steps of {steps} ({} × {} samples, sim_time {} s, dt {} s)\n  median {:.3} ms, p99 {:.3} ms\n  {arcs} arcs, up to {poses} simulated poses per step, {:.1} ns per pose at the median\n",
        times.len(),
        cfg.samples_v,
        cfg.samples_w,
        cfg.sim_time,
        cfg.dt,
        q(0.5),
        q(0.99),
        q(0.5) * 1e6 / poses.max(1) as f64
    )
}
