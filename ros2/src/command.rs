//! What goes out on `cmd_vel`. The controller's command goes to the base while it holds (its
//! deadline is ahead) and the loop may move the robot (the supervisor says `ready` and the
//! odometry is fresh); a command beyond the limits, or whose deadline lies more than 1 s
//! ahead, is refused. Whenever a command stops
//! holding without a successor, or the loop may no longer move the robot, one zero Twist
//! goes out, so that a base whose own timeout is long stops all the same.

use navone_ipc::messages::VelocityMsg;

/// A command whose deadline lies further ahead than this is refused, ns: as a base driver
/// does, so that a command can never keep the robot moving long after its sender is gone.
pub const MAX_HORIZON_NS: u64 = 1_000_000_000;

/// What to publish now.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Out {
    /// Forward speed (m/s) and turn rate (rad/s, positive left).
    Drive {
        v: f64,
        w: f64,
    },
    Zero,
    Nothing,
}

pub struct CommandGate {
    max_v: f64,
    max_w: f64,
    /// The deadline of the command the base is driving on (monotonic ns), if one is.
    holding_until: Option<u64>,
}

impl CommandGate {
    pub fn new(max_v: f64, max_w: f64) -> Self {
        Self {
            max_v,
            max_w,
            holding_until: None,
        }
    }

    /// A command from the controller at `now`; `allowed`: the loop may move the robot. The
    /// error says why a command was refused (a zero went out instead if one was due).
    pub fn command(&mut self, c: &VelocityMsg, now: u64, allowed: bool) -> (Out, Option<String>) {
        if c.v.abs() > self.max_v || c.w.abs() > self.max_w {
            let why = format!(
                "command ({:.3} m/s, {:.3} rad/s) beyond the limits ({} m/s, {} rad/s)",
                c.v, c.w, self.max_v, self.max_w
            );
            return (self.halt(), Some(why));
        }
        if c.deadline_ns > now.saturating_add(MAX_HORIZON_NS) {
            let ahead = (c.deadline_ns - now) as f64 * 1e-9;
            let why = format!("command deadline {ahead:.3} s ahead; at most 1 s");
            return (self.halt(), Some(why));
        }
        if !allowed || now >= c.deadline_ns {
            return (self.halt(), None);
        }
        self.holding_until = Some(c.deadline_ns);
        (Out::Drive { v: c.v, w: c.w }, None)
    }

    /// On every tick: a zero when the held command lapsed or the robot may no longer move.
    pub fn tick(&mut self, now: u64, allowed: bool) -> Out {
        match self.holding_until {
            Some(deadline) if !allowed || now >= deadline => self.halt(),
            _ => Out::Nothing,
        }
    }

    /// A zero if the base is driving on a command, else nothing.
    fn halt(&mut self) -> Out {
        match self.holding_until.take() {
            Some(_) => Out::Zero,
            None => Out::Nothing,
        }
    }

    /// Whether the base is driving on a command.
    pub fn holding(&self) -> bool {
        self.holding_until.is_some()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    fn cmd(v: f64, w: f64, deadline_ns: u64) -> VelocityMsg {
        VelocityMsg {
            v,
            w,
            deadline_ns,
            ..Default::default()
        }
    }

    #[test]
    fn a_command_drives_until_its_deadline_then_one_zero_goes_out() {
        let mut g = CommandGate::new(1.0, 2.0);
        assert_eq!(
            g.command(&cmd(0.3, 0.1, 200 * MS), 0, true).0,
            Out::Drive { v: 0.3, w: 0.1 }
        );
        assert_eq!(g.tick(100 * MS, true), Out::Nothing);
        assert_eq!(g.tick(200 * MS, true), Out::Zero);
        assert_eq!(
            g.tick(300 * MS, true),
            Out::Nothing,
            "one zero, not a stream"
        );
        // A command that arrives already lapsed drives nothing.
        assert_eq!(
            g.command(&cmd(0.3, 0.0, 100 * MS), 150 * MS, true).0,
            Out::Nothing
        );
    }

    #[test]
    fn losing_the_loop_stops_the_base_at_once() {
        let mut g = CommandGate::new(1.0, 2.0);
        g.command(&cmd(0.3, 0.0, 500 * MS), 0, true);
        assert_eq!(g.tick(10 * MS, false), Out::Zero);
        assert!(!g.holding());
        g.command(&cmd(0.3, 0.0, 500 * MS), 20 * MS, true);
        assert_eq!(
            g.command(&cmd(0.3, 0.0, 500 * MS), 30 * MS, false).0,
            Out::Zero
        );
        assert_eq!(
            g.command(&cmd(0.3, 0.0, 500 * MS), 40 * MS, false).0,
            Out::Nothing
        );
    }

    #[test]
    fn a_deadline_too_far_ahead_is_refused_and_stops_the_base() {
        let mut g = CommandGate::new(1.0, 2.0);
        g.command(&cmd(0.3, 0.0, 500 * MS), 0, true);
        let (out, why) = g.command(&cmd(0.3, 0.0, 5_000 * MS), 10 * MS, true);
        assert_eq!(out, Out::Zero);
        assert!(why.unwrap().contains("deadline"));
    }

    #[test]
    fn a_command_beyond_the_limits_is_refused_and_stops_the_base() {
        let mut g = CommandGate::new(1.0, 2.0);
        g.command(&cmd(0.3, 0.0, 500 * MS), 0, true);
        let (out, why) = g.command(&cmd(1.5, 0.0, 500 * MS), 10 * MS, true);
        assert_eq!(out, Out::Zero);
        assert!(why.unwrap().contains("beyond the limits"));
        let (out, why) = g.command(&cmd(0.0, -2.5, 500 * MS), 20 * MS, true);
        assert_eq!(out, Out::Nothing);
        assert!(why.is_some());
    }
}
