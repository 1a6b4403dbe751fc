//! The replan rules of a launch config and what each has seen since the current plan came:
//! which rule, if any, asks for a replan now. Time is passed in, so the rules run on any
//! clock (the tests drive them on a simulated one).

use crate::config::{ReplanKind, ReplanRule, Trigger};
use navone_runtime::ipc::messages::{ControllerState, ControllerStatusMsg, PlanKind, ReplanReason};
use std::time::Instant;

/// What a replan rule has seen since the current plan came.
#[derive(Clone, Copy)]
struct RuleState {
    /// When it last asked for a replan.
    fired: Option<Instant>,
    /// Since when the robot has been off the plan (`CrossTrack`).
    off_since: Option<Instant>,
    /// Progress and when it last grew by the rule's step (`NoProgress`).
    mark: (f64, Instant),
}

impl RuleState {
    fn new(now: Instant) -> Self {
        Self {
            fired: None,
            off_since: None,
            mark: (0.0, now),
        }
    }
}

/// What the rules look at.
#[derive(Clone, Copy)]
pub struct Situation {
    pub status: ControllerStatusMsg,
    /// When the plan the controller follows came.
    pub plan_at: Instant,
    /// The mapper has published a map that no plan was made on yet.
    pub map_changed: bool,
}

pub struct Rules {
    rules: Vec<ReplanRule>,
    states: Vec<RuleState>,
}

impl Rules {
    pub fn new(rules: Vec<ReplanRule>, now: Instant) -> Self {
        let states = vec![RuleState::new(now); rules.len()];
        Self { rules, states }
    }

    pub fn rule(&self, i: usize) -> &ReplanRule {
        &self.rules[i]
    }

    /// A new plan came: every rule starts watching it afresh (cooldowns run on).
    pub fn new_plan(&mut self, now: Instant) {
        for st in &mut self.states {
            *st = RuleState {
                fired: st.fired,
                ..RuleState::new(now)
            };
        }
    }

    /// Rule `i` asked for a replan at `now`: its cooldown starts.
    pub fn fired(&mut self, i: usize, now: Instant) {
        self.states[i].fired = Some(now);
    }

    /// The first rule that fires now, if any.
    pub fn due(&mut self, s: &Situation, now: Instant) -> Option<usize> {
        let secs = |since: Instant| now.saturating_duration_since(since).as_secs_f64();
        let following = s.status.state == ControllerState::FOLLOWING;
        for (i, rule) in self.rules.iter().enumerate() {
            let st = &mut self.states[i];
            if st.fired.is_some_and(|t| secs(t) < rule.cooldown_s) {
                // Off-track dwell restarts whenever the robot is back on track or not
                // following, cooldown or not.
                if !(following && s.status.cross_track_m > 0.0) {
                    st.off_since = None;
                }
                continue;
            }
            let fire = match rule.trigger {
                Trigger::CrossTrack { max_m, dwell_s } => {
                    if following && s.status.cross_track_m > max_m {
                        secs(*st.off_since.get_or_insert(now)) >= dwell_s
                    } else {
                        st.off_since = None;
                        false
                    }
                }
                Trigger::NoProgress { window_s, min_m } => {
                    // Not following, or progress grew by `min_m`: move the mark.
                    if !following || s.status.progress_m >= st.mark.0 + min_m {
                        st.mark = (s.status.progress_m, now);
                        false
                    } else {
                        secs(st.mark.1) >= window_s
                    }
                }
                Trigger::Blocked => s.status.state == ControllerState::BLOCKED,
                Trigger::MapUpdate => s.map_changed,
                Trigger::Period { s: period } => secs(s.plan_at) >= period,
            };
            if fire {
                return Some(i);
            }
        }
        None
    }
}

/// The wire codes of what rule `r` asks for: why, and which kind of planning.
pub fn request_of(r: &ReplanRule) -> (ReplanReason, PlanKind) {
    let reason = match r.trigger {
        Trigger::CrossTrack { .. } => ReplanReason::CROSS_TRACK,
        Trigger::NoProgress { .. } => ReplanReason::NO_PROGRESS,
        Trigger::Blocked => ReplanReason::BLOCKED,
        Trigger::MapUpdate => ReplanReason::MAP_UPDATE,
        Trigger::Period { .. } => ReplanReason::PERIODIC,
    };
    let kind = match r.kind {
        ReplanKind::Reextract => PlanKind::REEXTRACT,
        ReplanKind::Network => PlanKind::NETWORK,
    };
    (reason, kind)
}
