//! Where the fused depth comes from. `sensor`: each frame's own depth image. `multiview`:
//! from posed RGB alone — plane-sweep stereo on key frames ([`planesweep`]) plus the floor by
//! inverse perspective mapping once the floor plane is known ([`multiview`], over a whole
//! sequence), or frame by frame as a camera sends them, with the feet of what stands on the
//! floor ([`live`], the mapper node's). A learned depth network plugs in by implementing
//! [`DepthEstimator`]; nothing else changes.

pub mod live;
pub mod multiview;
pub mod planesweep;

use navone_rgbd::Intrinsics;
use navone_runtime::Pose;
use serde::Serialize;

/// The depth the mapper fuses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum DepthSource {
    /// The frames' own depth images.
    Sensor,
    /// Plane-sweep stereo from the posed RGB images (recorded depth ignored).
    Multiview,
    /// From the posed RGB images and labels frame by frame, as the live mapper does
    /// ([`live`]): the floor by its plane, obstacles' feet, stereo on each key frame from the
    /// frames before it.
    Live,
}

/// A frame as a depth estimator sees it: grey levels (0–255, row-major) at the processing
/// resolution, with its intrinsics and camera pose.
#[derive(Debug, Clone, Copy)]
pub struct DepthView<'a> {
    pub camera: &'a Intrinsics,
    pub pose: &'a Pose,
    pub gray: &'a [f32],
}

/// Estimates the key frame's z-depth in metres (0 = no estimate) into `out` (one value per
/// key-frame pixel), from the key frame and posed neighbours. A monocular network may
/// ignore the neighbours.
pub trait DepthEstimator {
    fn estimate(&mut self, key: &DepthView, neighbours: &[DepthView], out: &mut [f32]);

    /// Work of the last estimate in pixel-hypothesis evaluations, where that is meaningful.
    fn last_evaluations(&self) -> u64 {
        0
    }
}
