//! Frontier-based exploration (Yamauchi 1997; the paper's Step 1): the robot keeps a grid of
//! what its camera has seen (floor seen → free, anything else → occupied), repeatedly drives
//! to the nearest reachable place next to a frontier (a seen-free cell beside an unseen one),
//! looks around there, and stops when no frontier is left or coverage stops growing.

use super::camera::{render, CameraRig, View};
use super::solid::{Solid, CEILING};
use crate::grid::Clearance;
use navone_frontier::{FrontierGrid, Progress, StopRule};
use navone_runtime::geometry::yaw_of_direction;
use navone_runtime::map::{OCC_FREE, OCC_OBSTACLE, OCC_UNKNOWN};
use navone_runtime::{Pixel, Pose, FLOOR};

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExploreConfig {
    /// Distance between captured frames while driving, m.
    pub step_m: f64,
    /// Largest heading change between captured frames, degrees.
    pub turn_deg: f64,
    /// Robot radius: the explorer only drives where the footprint is clear, m.
    pub robot_radius_m: f64,
    /// A target is a reachable cell within this distance of a frontier, m.
    pub reach_m: f64,
    /// Frontier cells within this distance of a visited target are not chased again, m.
    pub blacklist_m: f64,
    /// Coverage has stopped growing when this many targets in a row added less than
    /// `min_gain` (a fraction of the free area seen so far).
    pub stall_targets: usize,
    pub min_gain: f64,
    /// Hard cap on the number of frames.
    pub max_frames: usize,
    /// Pixels (in both directions) per exploration-grid sample: the grid is updated from
    /// about 160 columns of each image.
    pub samples_across: u32,
}

impl Default for ExploreConfig {
    fn default() -> Self {
        Self {
            step_m: 0.25,
            turn_deg: 45.0,
            robot_radius_m: navone_runtime::body::Body::default().radius_m,
            reach_m: 0.5,
            blacklist_m: 1.0,
            stall_targets: 10,
            min_gain: 0.01,
            max_frames: 4000,
            samples_across: 160,
        }
    }
}

/// What an exploration did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExploreStats {
    pub frames: usize,
    pub targets: usize,
    /// Free cells of the true map that the camera saw, as a fraction of all free cells.
    pub coverage: f64,
}

struct Explorer<'a, F> {
    solid: &'a Solid,
    rig: CameraRig,
    cfg: ExploreConfig,
    /// What the camera has seen: floor free, anything else an obstacle, the rest unknown.
    known: Vec<u8>,
    passable: Vec<bool>,
    view: View,
    frames: usize,
    robot: (f64, f64, f64),
    on_frame: F,
}

impl<F: FnMut(&Pose, &View) -> anyhow::Result<()>> Explorer<'_, F> {
    fn w(&self) -> i64 {
        self.solid.map.width() as i64
    }

    fn h(&self) -> i64 {
        self.solid.map.height() as i64
    }

    fn index(&self, p: Pixel) -> Option<usize> {
        (p.row >= 0 && p.col >= 0 && p.row < self.h() && p.col < self.w())
            .then(|| (p.row * self.w() + p.col) as usize)
    }

    fn cell_of(&self, x: f64, z: f64) -> Pixel {
        self.solid.map.transform().world_to_pixel(x, z)
    }

    fn centre(&self, i: usize) -> (f64, f64) {
        let w = self.w() as usize;
        let p = self
            .solid
            .map
            .transform()
            .pixel_center_to_world(Pixel::new((i / w) as i64, (i % w) as i64));
        (p.x, p.y)
    }

    /// Renders the frame at the robot's pose, updates the grid and hands the frame on.
    fn capture(&mut self) -> anyhow::Result<bool> {
        if self.frames >= self.cfg.max_frames {
            return Ok(false);
        }
        let (x, z, yaw) = self.robot;
        let pose = self.rig.pose(x, z, yaw);
        render(self.solid, &self.rig, &pose, &mut self.view);
        let cam = self.rig.intrinsics;
        let rot = pose.rotation.to_rotation_matrix();
        let stride = (cam.width / self.cfg.samples_across.max(1)).max(1) as usize;
        for v in (0..cam.height as usize).step_by(stride) {
            for u in (0..cam.width as usize).step_by(stride) {
                let k = v * cam.width as usize + u;
                let d = self.view.depth[k] as f64;
                let label = self.view.labels.as_raw()[k];
                if d <= 0.0 || label == CEILING {
                    continue;
                }
                let p = pose.position + rot * cam.ray(u as f64, v as f64) * d;
                if let Some(i) = self.index(self.cell_of(p.x, p.z)) {
                    if label == FLOOR {
                        self.known[i] = OCC_FREE;
                    } else if self.known[i] == OCC_UNKNOWN {
                        self.known[i] = OCC_OBSTACLE;
                    }
                }
            }
        }
        self.frames += 1;
        (self.on_frame)(&pose, &self.view)?;
        Ok(true)
    }

    /// Turns in place to `yaw`, capturing at most every `turn_deg`.
    fn turn_to(&mut self, yaw: f64) -> anyhow::Result<bool> {
        let delta = navone_runtime::geometry::wrap_angle(yaw - self.robot.2);
        let steps = (delta.abs() / self.cfg.turn_deg.to_radians()).ceil() as usize;
        let start = self.robot.2;
        for k in 1..=steps {
            self.robot.2 = start + delta * k as f64 / steps as f64;
            if !self.capture()? {
                return Ok(false);
            }
        }
        self.robot.2 = yaw;
        Ok(true)
    }

    fn spin(&mut self) -> anyhow::Result<bool> {
        let n = (360.0 / self.cfg.turn_deg).ceil() as usize;
        for _ in 0..n {
            self.robot.2 += std::f64::consts::TAU / n as f64;
            if !self.capture()? {
                return Ok(false);
            }
        }
        Ok(true)
    }

    fn known_free(&self) -> usize {
        self.known.iter().filter(|&&k| k == OCC_FREE).count()
    }

    /// The cells to the nearest reachable place next to a frontier not blacklisted.
    fn next_target(&self, blacklist: &[bool]) -> Option<Vec<usize>> {
        let grid = FrontierGrid {
            width: self.w() as usize,
            height: self.h() as usize,
            occ: &self.known,
            passable: &self.passable,
            blacklist,
            seen_only: false,
            see_frontier: false,
            min_frontier: 1,
        };
        let reach = (self.cfg.reach_m / self.solid.map.meta.meters_per_pixel).ceil() as i64;
        let start = self.index(self.cell_of(self.robot.0, self.robot.1))?;
        grid.nearest_target(start, reach)
    }

    /// Drives along a cell path, capturing a frame every `step_m` facing the way ahead.
    fn drive(&mut self, path: &[usize]) -> anyhow::Result<bool> {
        let step = (self.cfg.step_m / self.solid.map.meta.meters_per_pixel)
            .round()
            .max(1.0) as usize;
        let mut k = 0;
        while k + 1 < path.len() {
            let next = (k + step).min(path.len() - 1);
            let (x, z) = self.centre(path[next]);
            let yaw = yaw_of_direction(x - self.robot.0, z - self.robot.1);
            if !self.turn_to(yaw)? {
                return Ok(false);
            }
            self.robot.0 = x;
            self.robot.1 = z;
            if !self.capture()? {
                return Ok(false);
            }
            k = next;
        }
        Ok(true)
    }
}

/// Explores the house from `start = (x, z, yaw)`, calling `on_frame` for every captured
/// frame (camera pose and images).
pub fn explore(
    solid: &Solid,
    rig: CameraRig,
    cfg: ExploreConfig,
    start: (f64, f64, f64),
    on_frame: impl FnMut(&Pose, &View) -> anyhow::Result<()>,
) -> anyhow::Result<ExploreStats> {
    let clear = Clearance::of(&solid.map);
    let radius = cfg.robot_radius_m / solid.map.meta.meters_per_pixel;
    let (w, h) = (solid.map.width() as i32, solid.map.height() as i32);
    let passable = (0..w * h)
        .map(|i| clear.at((i / w, i % w)) as f64 >= radius + 0.5)
        .collect();
    let n = (w * h) as usize;
    let mut ex = Explorer {
        solid,
        rig,
        cfg,
        known: vec![OCC_UNKNOWN; n],
        passable,
        view: View::new(&rig.intrinsics),
        frames: 0,
        robot: start,
        on_frame,
    };
    let rule = StopRule {
        targets: cfg.stall_targets,
        min_gain: cfg.min_gain,
    };
    let mut progress = Progress::new(cfg.blacklist_m, rule);
    let t = solid.map.transform();
    let mut running = ex.spin()?;
    while running {
        let before = ex.known_free();
        let blacklist = progress.blacklist(&t, w as usize, h as usize, None);
        let Some(path) = ex.next_target(&blacklist) else {
            break;
        };
        let target = *path.last().expect("a path ends at its target");
        running = ex.drive(&path)? && ex.spin()?;
        let after = ex.known_free();
        if progress.visited(ex.centre(target), after - before, after) {
            break;
        }
    }
    let truly_free = (0..n)
        .filter(|&i| solid.map.occ.as_raw()[i] == OCC_FREE)
        .count();
    let seen = (0..n)
        .filter(|&i| solid.map.occ.as_raw()[i] == OCC_FREE && ex.known[i] != OCC_UNKNOWN)
        .count();
    Ok(ExploreStats {
        frames: ex.frames,
        targets: progress.targets(),
        coverage: seen as f64 / truly_free.max(1) as f64,
    })
}
