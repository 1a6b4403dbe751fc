//! The run report: the mission result, every plan, replan and restart with its timing, the
//! per-stage latencies and the driven path, as JSON; and a picture of the map with every
//! plan and the driven trajectory.

use image::{Rgb, RgbImage};
use navone_ipc::messages::PlanKind;
use navone_mapper::score::MistakeAreas;
use navone_runtime::TopDownMap;
use serde::Serialize;

#[derive(Debug, Clone, Serialize)]
pub struct PlanRecord {
    pub id: u64,
    pub kind: &'static str,
    /// Seconds since the mission started.
    pub at_s: f64,
    /// Planning time in the planner, ms.
    pub plan_ms: f64,
    /// The replan request it answers (0: the instruction).
    pub request_id: u64,
    pub map_seq: u64,
    pub goal: [f64; 3],
    pub waypoints: Vec<[f64; 2]>,
}

#[derive(Debug, Clone, Serialize)]
pub struct ReplanRecord {
    pub id: u64,
    pub trigger: &'static str,
    pub kind: &'static str,
    pub at_s: f64,
    /// The controller's cross-track error when the request went out, m.
    pub cross_track_m: f64,
    /// Where the robot was then, `(x, z)` from the pose channel (the supervisor's own view,
    /// independent of the controller's).
    pub robot_xz: Option<[f64; 2]>,
    /// What the controller said when the request went out (`no_progress`, …).
    pub controller_reason: String,
    /// The plan that answered it and the time from request to that plan reaching the
    /// supervisor (the controller subscribes to the same channel).
    pub plan_id: Option<u64>,
    pub latency_ms: Option<f64>,
    /// Request to the first controller status that follows the new plan, ms (the status
    /// goes out every control step, so this is up to one control period late).
    pub controller_ms: Option<f64>,
}

/// A node lost during the mission: from when it was found lost to when it said `ready`
/// again, with how the robot was held meanwhile.
#[derive(Debug, Clone, Serialize)]
pub struct OutageRecord {
    pub node: String,
    /// When it was found lost, s since the mission started.
    pub at_s: f64,
    /// How: `exited (signal: 9 (SIGKILL))`, `heartbeat lost`, `worker busy for 16.0 s`.
    pub cause: String,
    /// Whether its process was restarted.
    pub restarted: bool,
    /// When the node said `ready` again.
    pub ready_again_s: Option<f64>,
    /// From the loss to the robot held still, s: the first command with both speeds zero,
    /// or, when the controller itself is down, the deadline of its last command.
    pub held_after_s: Option<f64>,
    /// Largest forward speed and turn rate commanded after the robot was held and before
    /// the node was back (m/s, rad/s).
    pub max_speed_while_down: f64,
    pub max_turn_while_down: f64,
}

/// Messages a node rejected, in all and per channel.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Rejected {
    pub total: u64,
    pub by_channel: std::collections::BTreeMap<String, u64>,
}

/// Whether the recording holds the whole run.
#[derive(Debug, Clone, Default, Serialize)]
pub struct RecordingStatus {
    pub path: Option<String>,
    pub complete: bool,
    /// Why it stopped early (a full disk, …).
    pub error: Option<String>,
}

#[derive(Debug, Clone, Default, Serialize)]
pub struct Percentiles {
    pub count: usize,
    pub p50: f64,
    pub p99: f64,
    pub max: f64,
}

impl Percentiles {
    pub fn of(mut v: Vec<f64>) -> Self {
        if v.is_empty() {
            return Self::default();
        }
        v.sort_by(f64::total_cmp);
        let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
        Self {
            count: v.len(),
            p50: at(0.5),
            p99: at(0.99),
            max: v[v.len() - 1],
        }
    }
}

#[derive(Debug, Clone, Default, Serialize)]
pub struct Latencies {
    /// Planner time for network plans and for re-extractions, ms.
    pub network_plan_ms: Percentiles,
    pub reextract_plan_ms: Percentiles,
    /// Replan request to new plan at the supervisor, ms, per kind.
    pub replan_network_ms: Percentiles,
    pub replan_reextract_ms: Percentiles,
    /// Replan request to the controller following the new plan, ms, per kind.
    pub replan_network_controller_ms: Percentiles,
    pub replan_reextract_controller_ms: Percentiles,
    /// Pose stamp to its arrival at the supervisor, ms.
    pub pose_age_ms: Percentiles,
    /// Instruction sent to the first plan, ms.
    pub first_plan_ms: Option<f64>,
}

#[derive(Debug, Clone, Default, Serialize)]
pub struct CpuUse {
    pub mission: Option<f64>,
    pub idle: Option<f64>,
}

#[derive(Debug, Clone, Serialize)]
pub struct RunReport {
    /// `reached`, `failed` or `aborted`; `running` in the snapshots written during the
    /// mission.
    pub result: &'static str,
    pub reason: String,
    /// Final distance to the episode's goal, where the goal is known.
    pub goal_distance_m: Option<f64>,
    pub namespace: String,
    pub instruction: String,
    pub episode: Option<String>,
    pub duration_s: f64,
    pub driven_length_m: f64,
    /// Pose samples whose footprint overlapped an obstacle cell of the map.
    pub collision_samples: usize,
    pub plans: Vec<PlanRecord>,
    pub replans: Vec<ReplanRecord>,
    /// Node processes started again after an exit.
    pub restarts: usize,
    pub outages: Vec<OutageRecord>,
    /// Per node (the supervisor included), the messages it dropped as invalid.
    pub rejected_messages: std::collections::BTreeMap<String, Rejected>,
    /// Per node, the inputs it let go because it was behind (the live mapper's camera
    /// frames while it integrates); nodes that dropped none are left out.
    pub dropped_inputs: std::collections::BTreeMap<String, u64>,
    pub recording: RecordingStatus,
    pub latencies: Latencies,
    /// Each node's CPU use during the mission and, with `idle_check_s`, while idle after
    /// it, in % of one core.
    pub cpu_percent: std::collections::BTreeMap<String, CpuUse>,
    /// `(x, z)` of the robot, a point every 2 cm.
    pub driven_path: Vec<[f64; 2]>,
    /// A mission in phases: each phase's outcome (this report is the last phase's).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub phases: Vec<PhaseSummary>,
    /// A serving launch: every mission that ended before this one, in order (this report
    /// is the current or last mission's).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub missions: Vec<MissionSummary>,
    /// After an explore phase: how the exploration went.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub exploration: Option<Exploration>,
    /// After an explore phase: the map the robot built, scored against the true house.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub map: Option<MapQuality>,
}

/// One phase of a mission in phases.
#[derive(Debug, Clone, Serialize)]
pub struct PhaseSummary {
    pub name: String,
    pub task: crate::config::Task,
    pub result: &'static str,
    pub reason: String,
    pub duration_s: f64,
    pub driven_length_m: f64,
    /// The phase's own report.
    pub report: String,
}

/// One mission of a serving launch.
#[derive(Debug, Clone, Serialize)]
pub struct MissionSummary {
    pub instruction: String,
    /// `reached`, `failed`, or `replaced` (a new instruction came while it ran).
    pub result: &'static str,
    pub reason: String,
    pub duration_s: f64,
    pub driven_length_m: f64,
    pub plans: usize,
    pub replans: usize,
    /// The mission's own report.
    pub report: String,
}

/// An exploration as the robot drove it.
#[derive(Debug, Clone, Serialize)]
pub struct Exploration {
    pub duration_s: f64,
    pub path_length_m: f64,
    /// Plans to frontiers the planner made.
    pub targets: usize,
    /// Share of the true house's free area the robot could reach (from where it started,
    /// with its footprint) that the built map observed; `None` without a true house.
    pub coverage: Option<f64>,
    pub reachable_free_m2: Option<f64>,
}

/// The built map against the true house (`navone_mapper::score`).
#[derive(Debug, Clone, Serialize)]
pub struct MapQuality {
    /// The scene folder the mapper wrote.
    pub path: String,
    pub free_iou: f64,
    pub semantic_accuracy: f64,
    /// Share of all the true free cells the map observed.
    pub coverage: f64,
    /// Rows, columns by which it lies off the truth ((0, 0): in register).
    pub alignment_cells: [i64; 2],
    #[serde(flatten)]
    pub mistakes: MistakeAreas,
    /// An image of where the map disagrees with the house, on the house's grid
    /// (`navone_mapper::score::disagreement`'s colours).
    pub disagreement: String,
}

impl RunReport {
    /// The report of a mission of `cfg` that has not started yet (aborted, no reason).
    pub fn new(cfg: &crate::config::LaunchConfig, instruction: &str) -> Self {
        Self {
            result: "running",
            reason: String::new(),
            goal_distance_m: None,
            namespace: cfg.namespace.clone(),
            instruction: instruction.to_string(),
            episode: cfg
                .episode
                .as_ref()
                .map(|e| format!("{}/{}", e.split, e.id)),
            duration_s: 0.0,
            driven_length_m: 0.0,
            collision_samples: 0,
            plans: vec![],
            replans: vec![],
            restarts: 0,
            outages: vec![],
            rejected_messages: Default::default(),
            dropped_inputs: Default::default(),
            recording: RecordingStatus::default(),
            latencies: Latencies::default(),
            cpu_percent: Default::default(),
            driven_path: vec![],
            phases: vec![],
            missions: vec![],
            exploration: None,
            map: None,
        }
    }

    /// A serving launch's next mission: what belongs to one mission starts afresh; the
    /// launch's restarts, outages, rejections and the list of missions carry on.
    pub fn next_mission(&mut self, instruction: &str) {
        self.result = "running";
        self.reason.clear();
        self.goal_distance_m = None;
        self.instruction = instruction.to_string();
        self.duration_s = 0.0;
        self.driven_length_m = 0.0;
        self.collision_samples = 0;
        self.plans.clear();
        self.replans.clear();
        self.driven_path.clear();
        self.latencies = Latencies::default();
    }

    /// Plans of `kind` made so far.
    pub fn plans_of(&self, kind: PlanKind) -> usize {
        self.plans.iter().filter(|p| p.kind == kind.name()).count()
    }

    /// Fills the percentiles of `latencies` from the plan and replan records and the poses'
    /// ages (`first_plan_ms` is kept as measured).
    pub fn summarise(&mut self, pose_ages_ms: Vec<f64>) {
        let plan_ms = |kind: &str| {
            Percentiles::of(
                self.plans
                    .iter()
                    .filter(|p| p.kind == kind)
                    .map(|p| p.plan_ms)
                    .collect(),
            )
        };
        let replan_ms = |kind: &str, f: fn(&ReplanRecord) -> Option<f64>| {
            Percentiles::of(
                self.replans
                    .iter()
                    .filter(|r| r.kind == kind)
                    .filter_map(f)
                    .collect(),
            )
        };
        self.latencies = Latencies {
            network_plan_ms: plan_ms("network"),
            reextract_plan_ms: plan_ms("reextract"),
            replan_network_ms: replan_ms("network", |r| r.latency_ms),
            replan_reextract_ms: replan_ms("reextract", |r| r.latency_ms),
            replan_network_controller_ms: replan_ms("network", |r| r.controller_ms),
            replan_reextract_controller_ms: replan_ms("reextract", |r| r.controller_ms),
            pose_age_ms: Percentiles::of(pose_ages_ms),
            first_plan_ms: self.latencies.first_plan_ms,
        };
    }
}

fn draw_polyline(img: &mut RgbImage, map: &TopDownMap, pts: &[[f64; 2]], colour: Rgb<u8>) {
    let t = map.transform();
    let px = |p: [f64; 2]| {
        let (r, c) = t.world_to_continuous(p[0], p[1]);
        (c as f32, r as f32)
    };
    for w in pts.windows(2) {
        imageproc::drawing::draw_line_segment_mut(img, px(w[0]), px(w[1]), colour);
    }
}

/// The map's RGB layer with every plan (older ones lighter), the driven path in red, the
/// start in blue and the episode's goal, where known, in green.
pub fn draw(map: &TopDownMap, report: &RunReport, goal: Option<[f64; 2]>) -> RgbImage {
    let mut img = map.rgb.clone();
    let n = report.plans.len();
    for (i, p) in report.plans.iter().enumerate() {
        let shade = if i + 1 == n { 0 } else { 150 };
        draw_polyline(&mut img, map, &p.waypoints, Rgb([255, 200, shade]));
    }
    draw_polyline(&mut img, map, &report.driven_path, Rgb([220, 20, 20]));
    let t = map.transform();
    let mut dot = |p: [f64; 2], colour: Rgb<u8>| {
        let (r, c) = t.world_to_continuous(p[0], p[1]);
        imageproc::drawing::draw_filled_circle_mut(&mut img, (c as i32, r as i32), 4, colour);
    };
    if let Some(start) = report.driven_path.first() {
        dot(*start, Rgb([30, 60, 230]));
    }
    if let Some(g) = goal {
        dot(g, Rgb([20, 180, 40]));
    }
    img
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_pick_the_ranked_values() {
        let p = Percentiles::of((1..=100).map(f64::from).collect());
        assert_eq!((p.count, p.max), (100, 100.0));
        assert!((p.p50 - 51.0).abs() < 1.0 && p.p99 >= 99.0);
        assert_eq!(Percentiles::of(vec![]).count, 0);
    }
}
