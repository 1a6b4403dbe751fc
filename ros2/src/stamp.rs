//! ROS header stamps to the loop's stamps, once, on arrival. A ROS stamp is ROS time (the
//! wall clock of the computer that stamped it); every stamp inside the loop is
//! `CLOCK_MONOTONIC`, which decides staleness. A message's age on arrival (wall now minus its
//! stamp) carries over: its monotonic stamp is the monotonic now less that age.

use navone_recording::ros_msgs::Time;
use thiserror::Error;

#[derive(Debug, Error, PartialEq)]
pub enum StampError {
    #[error("stamp {sec}.{nanosec:09} is not a time (negative, or nanoseconds ≥ 1e9)")]
    Invalid { sec: i32, nanosec: u32 },
    #[error("stamped {ahead_s:.3} s in the future (at most {max_s} s): is the robot's clock synchronised?")]
    Future { ahead_s: f64, max_s: f64 },
    #[error("stamped {age_s:.3} s ago (at most {max_s} s)")]
    Stale { age_s: f64, max_s: f64 },
}

/// How far a stamp may lie ahead of the wall clock, or behind it, ns.
#[derive(Debug, Clone, Copy)]
pub struct StampLimits {
    pub max_future_ns: u64,
    pub max_age_ns: u64,
}

impl StampLimits {
    pub fn new(max_future_s: f64, max_age_s: f64) -> Self {
        Self {
            max_future_ns: (max_future_s * 1e9) as u64,
            max_age_ns: (max_age_s * 1e9) as u64,
        }
    }

    /// The monotonic stamp of a message stamped `stamp`, received at wall-clock `wall_now`
    /// and monotonic `mono_now` (both ns).
    pub fn to_monotonic(
        &self,
        stamp: Time,
        wall_now: u64,
        mono_now: u64,
    ) -> Result<u64, StampError> {
        if stamp.sec < 0 || stamp.nanosec >= 1_000_000_000 {
            return Err(StampError::Invalid {
                sec: stamp.sec,
                nanosec: stamp.nanosec,
            });
        }
        let ros = ros_ns(stamp);
        if ros > wall_now.saturating_add(self.max_future_ns) {
            return Err(StampError::Future {
                ahead_s: (ros - wall_now) as f64 * 1e-9,
                max_s: self.max_future_ns as f64 * 1e-9,
            });
        }
        let age = wall_now.saturating_sub(ros);
        if age > self.max_age_ns {
            return Err(StampError::Stale {
                age_s: age as f64 * 1e-9,
                max_s: self.max_age_ns as f64 * 1e-9,
            });
        }
        Ok(mono_now.saturating_sub(age))
    }
}

/// A ROS stamp in nanoseconds (a negative one as 0).
pub fn ros_ns(stamp: Time) -> u64 {
    (stamp.sec.max(0) as u64) * 1_000_000_000 + stamp.nanosec as u64
}

/// A wall-clock time in nanoseconds as a ROS stamp.
pub fn ros_time(wall_ns: u64) -> Time {
    Time::from_ns(wall_ns)
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: u64 = 1_000_000_000;

    fn at(ns: u64) -> Time {
        Time::from_ns(ns)
    }

    #[test]
    fn a_message_keeps_its_age_across_the_clocks() {
        let l = StampLimits::new(0.5, 1.0);
        let (wall, mono) = (1_700_000_000 * S, 5_000 * S);
        assert_eq!(
            l.to_monotonic(at(wall - S / 10), wall, mono),
            Ok(mono - S / 10)
        );
        // A little ahead (clocks a few ms apart) counts as now.
        assert_eq!(l.to_monotonic(at(wall + S / 100), wall, mono), Ok(mono));
    }

    #[test]
    fn future_stale_and_malformed_stamps_are_refused() {
        let l = StampLimits::new(0.5, 1.0);
        let (wall, mono) = (1_700_000_000 * S, 5_000 * S);
        assert!(matches!(
            l.to_monotonic(at(wall + 10 * S), wall, mono),
            Err(StampError::Future { ahead_s, .. }) if (ahead_s - 10.0).abs() < 1e-6
        ));
        assert!(matches!(
            l.to_monotonic(at(wall - 2 * S), wall, mono),
            Err(StampError::Stale { .. })
        ));
        // A zero stamp (a driver that never sets it) is 54 years stale, not "now".
        assert!(matches!(
            l.to_monotonic(Time::default(), wall, mono),
            Err(StampError::Stale { .. })
        ));
        let bad = Time {
            sec: 1,
            nanosec: 1_500_000_000,
        };
        assert!(matches!(
            l.to_monotonic(bad, wall, mono),
            Err(StampError::Invalid { .. })
        ));
        let bad = Time {
            sec: -1,
            nanosec: 0,
        };
        assert!(matches!(
            l.to_monotonic(bad, wall, mono),
            Err(StampError::Invalid { .. })
        ));
    }
}
