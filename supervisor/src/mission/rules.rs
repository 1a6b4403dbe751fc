//! The replan rules of a launch config and what each has seen since the current plan came:
//! which rule, if any, asks for a replan now. Time is passed in, so the rules run on any
//! clock (the tests drive them on a simulated one).

use crate::config::{ReplanKind, ReplanRule, Trigger};
use navone_ipc::messages::{ControllerState, ControllerStatusMsg, PlanKind, ReplanReason};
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
                Trigger::Arrived => s.status.state == ControllerState::REACHED,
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
        Trigger::Arrived => ReplanReason::ARRIVED,
    };
    let kind = match r.kind {
        ReplanKind::Reextract => PlanKind::REEXTRACT,
        ReplanKind::Network => PlanKind::NETWORK,
    };
    (reason, kind)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    fn rule(trigger: Trigger, cooldown_s: f64) -> ReplanRule {
        ReplanRule {
            trigger,
            kind: ReplanKind::Reextract,
            cooldown_s,
        }
    }

    fn following(cross_track_m: f64, progress_m: f64) -> ControllerStatusMsg {
        ControllerStatusMsg {
            state: ControllerState::FOLLOWING,
            cross_track_m,
            progress_m,
            ..Default::default()
        }
    }

    /// A simulated clock: `t0 + s` seconds.
    fn at(t0: Instant, s: f64) -> Instant {
        t0 + Duration::from_secs_f64(s)
    }

    #[test]
    fn cross_track_fires_after_its_dwell_and_not_again_within_its_cooldown() {
        let t0 = Instant::now();
        let mut rules = Rules::new(
            vec![rule(
                Trigger::CrossTrack {
                    max_m: 0.5,
                    dwell_s: 0.5,
                },
                2.0,
            )],
            t0,
        );
        let off = || Situation {
            status: following(0.8, 1.0),
            plan_at: t0,
            map_changed: false,
        };
        assert_eq!(rules.due(&off(), at(t0, 0.0)), None, "dwell starts");
        assert_eq!(rules.due(&off(), at(t0, 0.4)), None, "still dwelling");
        assert_eq!(rules.due(&off(), at(t0, 0.6)), Some(0));
        rules.fired(0, at(t0, 0.6));
        assert_eq!(rules.due(&off(), at(t0, 2.0)), None, "cooldown");
        // Back on track during the cooldown resets the dwell.
        let on = Situation {
            status: following(0.0, 1.0),
            plan_at: t0,
            map_changed: false,
        };
        assert_eq!(rules.due(&on, at(t0, 2.4)), None);
        assert_eq!(rules.due(&off(), at(t0, 2.7)), None, "a new dwell starts");
        assert_eq!(rules.due(&off(), at(t0, 3.3)), Some(0));
    }

    #[test]
    fn no_progress_fires_after_its_window_unless_progress_grows() {
        let t0 = Instant::now();
        let mut rules = Rules::new(
            vec![rule(
                Trigger::NoProgress {
                    window_s: 10.0,
                    min_m: 0.2,
                },
                10.0,
            )],
            t0,
        );
        let s = |progress| Situation {
            status: following(0.0, progress),
            plan_at: t0,
            map_changed: false,
        };
        assert_eq!(rules.due(&s(0.1), at(t0, 9.0)), None);
        assert_eq!(rules.due(&s(0.15), at(t0, 10.5)), Some(0));
        // Progress by the step moves the mark.
        let mut rules = Rules::new(rules.rules.clone(), t0);
        assert_eq!(rules.due(&s(0.3), at(t0, 9.0)), None);
        assert_eq!(rules.due(&s(0.35), at(t0, 15.0)), None);
        assert_eq!(rules.due(&s(0.35), at(t0, 19.5)), Some(0));
    }

    #[test]
    fn a_new_plan_restarts_the_watch_but_not_the_cooldown() {
        let t0 = Instant::now();
        let mut rules = Rules::new(
            vec![
                rule(Trigger::Period { s: 5.0 }, 1.0),
                rule(Trigger::MapUpdate, 1.0),
                rule(Trigger::Blocked, 5.0),
            ],
            t0,
        );
        let plan_at = at(t0, 0.0);
        let s = Situation {
            status: following(0.0, 0.0),
            plan_at,
            map_changed: false,
        };
        assert_eq!(rules.due(&s, at(t0, 4.0)), None);
        assert_eq!(rules.due(&s, at(t0, 5.5)), Some(0));
        rules.fired(0, at(t0, 5.5));
        let new_plan = Situation {
            plan_at: at(t0, 5.6),
            ..s
        };
        rules.new_plan(at(t0, 5.6));
        assert_eq!(rules.due(&new_plan, at(t0, 6.0)), None);
        let changed = Situation {
            map_changed: true,
            ..new_plan
        };
        assert_eq!(rules.due(&changed, at(t0, 6.0)), Some(1));
        let blocked = Situation {
            status: ControllerStatusMsg {
                state: ControllerState::BLOCKED,
                ..Default::default()
            },
            ..new_plan
        };
        assert_eq!(rules.due(&blocked, at(t0, 6.0)), Some(2));
        rules.fired(2, at(t0, 6.0));
        assert_eq!(rules.due(&blocked, at(t0, 8.0)), None, "blocked's cooldown");
    }
}
