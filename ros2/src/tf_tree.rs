//! The robot's own transforms as `/tf_static` and `/tf` give them (`base_link →
//! camera_link → camera_color_optical_frame`, what `robot_state_publisher` sends from the
//! URDF): the newest transform of each frame to its parent, and the chain from a frame up to
//! the base composed on demand. Time is not kept: a camera mount is static, or moves slowly
//! next to the odometry (a pan unit).

use crate::localisation::{isometry, PoseError};
use nalgebra::Isometry3;
use navone_recording::ros_msgs::{TfMessage, TransformStamped};
use std::collections::HashMap;
use thiserror::Error;

/// Longer chains are taken for a loop in the tree.
const MAX_HOPS: usize = 32;

#[derive(Debug, Error, PartialEq)]
pub enum TfError {
    #[error(
        "no transform from {base} to {frame} on /tf or /tf_static (the camera's mount, which \
         robot_state_publisher sends from the robot's URDF)"
    )]
    NoPath { base: String, frame: String },
    #[error("the TF tree above {frame} has a loop")]
    Loop { frame: String },
}

#[derive(Default)]
pub struct TfTree {
    /// Child frame → (its parent, parent → child).
    parents: HashMap<String, (String, Isometry3<f64>)>,
}

impl TfTree {
    /// Takes every transform of a message; a non-finite one refuses the message whole.
    /// (Checked first, then converted again as taken: nothing is allocated per message.)
    pub fn insert(&mut self, m: &TfMessage) -> Result<(), PoseError> {
        let iso = |t: &TransformStamped| {
            isometry(
                "a TF transform",
                &t.transform.translation,
                &t.transform.rotation,
            )
        };
        for t in &m.transforms {
            iso(t)?;
        }
        for t in &m.transforms {
            let iso = iso(t)?;
            let parent = &t.header.frame_id;
            match self.parents.get_mut(&t.child_frame_id) {
                Some((p, old)) if p == parent => *old = iso,
                _ => {
                    self.parents
                        .insert(t.child_frame_id.clone(), (parent.clone(), iso));
                }
            }
        }
        Ok(())
    }

    /// `base → frame`, composed along the tree.
    pub fn lookup(&self, base: &str, frame: &str) -> Result<Isometry3<f64>, TfError> {
        let mut t = Isometry3::identity();
        let mut at = frame;
        for _ in 0..MAX_HOPS {
            if at == base {
                return Ok(t);
            }
            let Some((parent, iso)) = self.parents.get(at) else {
                return Err(TfError::NoPath {
                    base: base.into(),
                    frame: frame.into(),
                });
            };
            t = iso * t;
            at = parent;
        }
        Err(TfError::Loop {
            frame: frame.into(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use navone_recording::ros_msgs::{Header, Transform};

    fn tf(parent: &str, child: &str, xyz: [f64; 3], q: [f64; 4]) -> TfMessage {
        TfMessage {
            transforms: vec![TransformStamped {
                header: Header {
                    frame_id: parent.into(),
                    ..Default::default()
                },
                child_frame_id: child.into(),
                transform: Transform {
                    translation: xyz.into(),
                    rotation: q.into(),
                },
            }],
        }
    }

    #[test]
    fn a_chain_of_two_mounts_composes_parent_first() {
        let mut tree = TfTree::default();
        let h = std::f64::consts::FRAC_1_SQRT_2;
        // camera_link 0.1 m ahead and 0.3 m up; the optical frame turned 90° about its z.
        tree.insert(&tf(
            "base_link",
            "camera_link",
            [0.1, 0.0, 0.3],
            [0.0, 0.0, 0.0, 1.0],
        ))
        .unwrap();
        tree.insert(&tf(
            "camera_link",
            "optical",
            [0.0, 0.02, 0.0],
            [0.0, 0.0, h, h],
        ))
        .unwrap();
        let t = tree.lookup("base_link", "optical").unwrap();
        assert!((t.translation.vector - nalgebra::Vector3::new(0.1, 0.02, 0.3)).norm() < 1e-12);
        // The optical frame's x is the base's y.
        let x = t.rotation * nalgebra::Vector3::x();
        assert!((x - nalgebra::Vector3::y()).norm() < 1e-12, "{x}");
        assert_eq!(
            tree.lookup("base_link", "base_link").unwrap(),
            Isometry3::identity()
        );
        // A newer transform of a frame replaces the old one.
        tree.insert(&tf(
            "base_link",
            "camera_link",
            [0.2, 0.0, 0.3],
            [0.0, 0.0, 0.0, 1.0],
        ))
        .unwrap();
        let t = tree.lookup("base_link", "optical").unwrap();
        assert!((t.translation.x - 0.2).abs() < 1e-12);
    }

    #[test]
    fn a_missing_link_a_loop_and_a_nan_are_errors() {
        let mut tree = TfTree::default();
        let e = tree.lookup("base_link", "optical").unwrap_err();
        assert!(e.to_string().contains("base_link to optical"), "{e}");
        tree.insert(&tf("a", "b", [0.0; 3], [0.0, 0.0, 0.0, 1.0]))
            .unwrap();
        tree.insert(&tf("b", "a", [0.0; 3], [0.0, 0.0, 0.0, 1.0]))
            .unwrap();
        assert!(matches!(
            tree.lookup("base_link", "a"),
            Err(TfError::Loop { .. })
        ));
        assert!(tree
            .insert(&tf(
                "base_link",
                "c",
                [f64::NAN, 0.0, 0.0],
                [0.0, 0.0, 0.0, 1.0]
            ))
            .is_err());
        assert!(matches!(
            tree.lookup("base_link", "c"),
            Err(TfError::NoPath { .. })
        ));
    }
}
