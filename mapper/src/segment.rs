//! Where a frame's semantic labels come from. The mapper reads one label per pixel (the
//! label set of its config: MP3D categories, or ADE20K ids that it maps to them); a
//! [`Segmenter`] writes them into the frame before it is fused. In simulation the renderer's
//! labels travel with the frame and stand in for a segmenter ([`RenderedLabels`]). A real
//! one plugs in here: an ADE20K-trained network (SegFormer, Mask2Former; the paper uses
//! Mask2Former) run with candle on the frame's RGB, its output ids written as the labels
//! and the mapper's config set to `labels: Ade20k`.

use navone_rgbd::RgbdFrame;
use thiserror::Error;

#[derive(Debug, Error)]
pub enum SegmentError {
    #[error("frame at t = {t}: {problem}")]
    Frame { t: f64, problem: String },
}

/// Labels a frame's pixels in place (`frame.labels`, one id per RGB pixel).
pub trait Segmenter: Send {
    fn segment(&mut self, frame: &mut RgbdFrame) -> Result<(), SegmentError>;
}

/// The labels that came with the frame (the simulator's renderer): checked, not changed.
#[derive(Debug, Default, Clone, Copy)]
pub struct RenderedLabels;

impl Segmenter for RenderedLabels {
    fn segment(&mut self, frame: &mut RgbdFrame) -> Result<(), SegmentError> {
        let bad = |problem: String| SegmentError::Frame {
            t: frame.t,
            problem,
        };
        match &frame.labels {
            None => Err(bad(
                "no labels came with it, and the rendered labels are this mapper's segmenter \
                 (the camera must send them)"
                    .into(),
            )),
            Some(l) if l.dimensions() != frame.rgb.dimensions() => Err(bad(format!(
                "labels are {}×{} for a {}×{} image",
                l.width(),
                l.height(),
                frame.rgb.width(),
                frame.rgb.height()
            ))),
            Some(_) => Ok(()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::{GrayImage, RgbImage};
    use navone_runtime::Pose;

    fn frame(labels: Option<GrayImage>) -> RgbdFrame {
        RgbdFrame {
            t: 2.5,
            rgb: RgbImage::new(4, 3),
            depth: vec![0.0; 12],
            labels,
            pose: Pose::from_yaw(0.0, 0.0, 0.0, 0.0),
        }
    }

    #[test]
    fn rendered_labels_are_kept_and_missing_or_misshapen_ones_named() {
        let mut f = frame(Some(GrayImage::from_pixel(4, 3, image::Luma([7]))));
        RenderedLabels.segment(&mut f).unwrap();
        assert_eq!(f.labels.unwrap().get_pixel(3, 2).0[0], 7);
        let e = RenderedLabels
            .segment(&mut frame(None))
            .unwrap_err()
            .to_string();
        assert!(e.contains("t = 2.5") && e.contains("no labels"), "{e}");
        let mut f = frame(Some(GrayImage::new(2, 2)));
        let e = RenderedLabels.segment(&mut f).unwrap_err().to_string();
        assert!(e.contains("2×2 for a 4×3"), "{e}");
    }
}
