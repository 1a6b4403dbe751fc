//! The recent odometry by ROS stamp. A camera frame arrives later than the odometry of the
//! moment it was taken (exposure, readout, registration, the network), so its pose is the
//! odometry at its own stamp, interpolated between the two samples about it, never the
//! newest. The history is a fixed ring: nothing is allocated once it is made.

use nalgebra::Isometry3;
use std::collections::VecDeque;
use thiserror::Error;

/// Samples kept: 5 s of odometry at 50 Hz, 50 s at 5 Hz.
pub const CAPACITY: usize = 256;
/// A stamp this far past the newest odometry still takes the newest, ns (odometry and a
/// camera that run at the same rate stamp a few ms apart either way).
pub const MAX_AHEAD_NS: u64 = 50_000_000;

#[derive(Debug, Error, PartialEq)]
pub enum HistoryError {
    #[error("no odometry yet")]
    Empty,
    #[error("stamped {by_s:.3} s before the oldest odometry kept")]
    TooOld { by_s: f64 },
    #[error("stamped {by_s:.3} s after the newest odometry (at most {max_s} s)")]
    Ahead { by_s: f64, max_s: f64 },
}

pub struct OdomHistory {
    /// `(ROS stamp ns, odom → base)`, oldest first.
    samples: VecDeque<(u64, Isometry3<f64>)>,
}

impl Default for OdomHistory {
    fn default() -> Self {
        Self {
            samples: VecDeque::with_capacity(CAPACITY),
        }
    }
}

impl OdomHistory {
    /// Takes a sample; one not newer than the newest (a reordered or repeated message) is
    /// left out, so the ring stays in stamp order.
    pub fn push(&mut self, ros_ns: u64, pose: Isometry3<f64>) {
        if self.samples.back().is_some_and(|(t, _)| *t >= ros_ns) {
            return;
        }
        if self.samples.len() == CAPACITY {
            self.samples.pop_front();
        }
        self.samples.push_back((ros_ns, pose));
    }

    /// `odom → base` at `ros_ns`.
    pub fn at(&self, ros_ns: u64) -> Result<Isometry3<f64>, HistoryError> {
        let (&(first, first_pose), &(last, last_pose)) = self
            .samples
            .front()
            .zip(self.samples.back())
            .ok_or(HistoryError::Empty)?;
        if ros_ns >= last {
            let by = ros_ns - last;
            return match by <= MAX_AHEAD_NS {
                true => Ok(last_pose),
                false => Err(HistoryError::Ahead {
                    by_s: by as f64 * 1e-9,
                    max_s: MAX_AHEAD_NS as f64 * 1e-9,
                }),
            };
        }
        if ros_ns < first {
            return Err(HistoryError::TooOld {
                by_s: (first - ros_ns) as f64 * 1e-9,
            });
        }
        if ros_ns == first {
            return Ok(first_pose);
        }
        // The first sample after the stamp; the one before it is at or before the stamp.
        let i = self.samples.partition_point(|(t, _)| *t <= ros_ns);
        let (t0, p0) = self.samples[i - 1];
        let (t1, p1) = self.samples[i];
        let f = (ros_ns - t0) as f64 / (t1 - t0) as f64;
        Ok(p0.lerp_slerp(&p1, f))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion, Vector3};

    fn pose(x: f64, yaw: f64) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(x, 0.0, 0.0),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
        )
    }

    #[test]
    fn a_stamp_between_two_samples_is_placed_between_them() {
        let mut h = OdomHistory::default();
        assert_eq!(h.at(5), Err(HistoryError::Empty));
        h.push(1_000_000_000, pose(0.0, 0.0));
        h.push(1_020_000_000, pose(0.2, 0.4));
        let p = h.at(1_005_000_000).unwrap();
        assert!((p.translation.x - 0.05).abs() < 1e-12, "{p}");
        assert!((p.rotation.angle() - 0.1).abs() < 1e-12, "{p}");
        assert_eq!(h.at(1_000_000_000).unwrap(), pose(0.0, 0.0));
        // A little past the newest: the newest; far past or before the oldest: refused.
        assert_eq!(h.at(1_060_000_000).unwrap(), pose(0.2, 0.4));
        assert!(matches!(
            h.at(1_100_000_000),
            Err(HistoryError::Ahead { .. })
        ));
        assert!(matches!(
            h.at(999_000_000),
            Err(HistoryError::TooOld { .. })
        ));
    }

    #[test]
    fn the_ring_keeps_the_newest_samples_in_order() {
        let mut h = OdomHistory::default();
        for i in 0..(CAPACITY as u64 + 10) {
            h.push(1000 + i * 10, pose(i as f64, 0.0));
        }
        // A repeated or older stamp is left out.
        h.push(1000, pose(-1.0, 0.0));
        assert_eq!(h.samples.len(), CAPACITY);
        assert!(matches!(h.at(1000), Err(HistoryError::TooOld { .. })));
        let newest = 1000 + (CAPACITY as u64 + 9) * 10;
        assert_eq!(h.at(newest).unwrap().translation.x, (CAPACITY + 9) as f64);
        assert_eq!(
            h.at(newest - 5).unwrap().translation.x,
            (CAPACITY + 8) as f64 + 0.5
        );
    }
}
