//! Camera frames on the wire: a [`FrameHeader`] (intrinsics, camera pose, size) as the user
//! header of a `[u8]` sample whose payload is `rgb | depth (u16 LE) | labels`. The header is
//! checked before the payload is read: sizes with checked arithmetic and a bound on each
//! side, intrinsics positive and finite, the pose finite.

use super::MessageError;
use iceoryx2::prelude::ZeroCopySend;
use image::{GrayImage, RgbImage};
use navone_rgbd::{FrameView, Intrinsics, RgbdFrame};
use navone_runtime::geometry::Pose;

/// Longest side of a camera image on the wire, pixels.
pub const MAX_FRAME_SIDE: u32 = 8192;

/// The user header of a camera-frame sample; the payload is `rgb | depth (u16 LE, scaled
/// by depth_scale) | labels (when has_labels)`.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("navone::FrameHeader/v2")]
#[repr(C)]
pub struct FrameHeader {
    /// `CLOCK_MONOTONIC`, ns.
    pub stamp_ns: u64,
    pub seq: u64,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    pub depth_scale: f64,
    pub position: [f64; 3],
    /// `[x, y, z, w]`.
    pub rotation: [f64; 4],
    pub width: u32,
    pub height: u32,
    pub has_labels: u32,
    pub _pad: u32,
}

/// Bytes of a camera-frame payload; `None` for an empty image or a side over
/// [`MAX_FRAME_SIDE`].
pub fn frame_payload_len(width: u32, height: u32, labels: bool) -> Option<usize> {
    let ok = |s: u32| (1..=MAX_FRAME_SIDE).contains(&s);
    (ok(width) && ok(height))
        .then(|| {
            (width as usize)
                .checked_mul(height as usize)?
                .checked_mul(5 + labels as usize)
        })
        .flatten()
}

impl FrameHeader {
    pub fn new(f: &FrameView, seq: u64) -> Self {
        let c = f.camera;
        Self {
            stamp_ns: (f.t * 1e9).round() as u64,
            seq,
            fx: c.fx,
            fy: c.fy,
            cx: c.cx,
            cy: c.cy,
            depth_scale: c.depth_scale,
            position: f.pose.position_xyz(),
            rotation: f.pose.rotation_xyzw(),
            width: c.width,
            height: c.height,
            has_labels: f.labels.is_some() as u32,
            _pad: 0,
        }
    }

    /// Payload bytes of a frame with this header; `None` when the size is out of bounds.
    pub fn payload_len(&self) -> Option<usize> {
        frame_payload_len(self.width, self.height, self.has_labels != 0)
    }

    pub fn intrinsics(&self) -> Intrinsics {
        Intrinsics {
            width: self.width,
            height: self.height,
            fx: self.fx,
            fy: self.fy,
            cx: self.cx,
            cy: self.cy,
            depth_scale: self.depth_scale,
        }
    }
}

/// Writes a frame into `out` (exactly [`FrameHeader::payload_len`] bytes).
pub fn write_frame_payload(f: &FrameView, out: &mut [u8]) {
    let n = f.rgb.as_raw().len() / 3;
    out[..3 * n].copy_from_slice(f.rgb.as_raw());
    let scale = f.camera.depth_scale as f32;
    for (o, &d) in out[3 * n..5 * n].chunks_exact_mut(2).zip(f.depth) {
        let v = (d * scale).round().clamp(0.0, u16::MAX as f32) as u16;
        o.copy_from_slice(&v.to_le_bytes());
    }
    if let Some(l) = f.labels {
        out[5 * n..6 * n].copy_from_slice(l.as_raw());
    }
}

/// A received camera frame, decoded.
#[derive(Debug, Clone)]
pub struct CameraFrame {
    pub stamp_ns: u64,
    pub seq: u64,
    pub camera: Intrinsics,
    /// `t` is the stamp in seconds.
    pub frame: RgbdFrame,
}

impl CameraFrame {
    pub fn view(&self) -> FrameView<'_> {
        self.frame.view(&self.camera)
    }
}

/// A camera-frame payload checked against its header, as its layers (no byte copied).
#[derive(Debug, Clone, Copy)]
pub struct FrameLayers<'a> {
    pub pose: Pose,
    pub rgb: &'a [u8],
    /// `u16` little-endian, scaled by the header's `depth_scale`.
    pub depth: &'a [u8],
    pub labels: Option<&'a [u8]>,
}

/// Validates a camera frame (the header: size, intrinsics, pose, the labels flag, before any
/// byte of the payload is looked at; then the payload's size) and splits it into its layers.
pub fn frame_layers<'a>(
    h: &FrameHeader,
    payload: &'a [u8],
) -> Result<FrameLayers<'a>, MessageError> {
    let bad = |problem: String| MessageError::Invalid {
        what: "camera frame header",
        problem,
    };
    let expected = h.payload_len().ok_or_else(|| {
        bad(format!(
            "{}×{} pixels; expected 1 to {MAX_FRAME_SIDE} on each side",
            h.width, h.height
        ))
    })?;
    if h.has_labels > 1 {
        return Err(bad(format!("has_labels {}; expected 0 or 1", h.has_labels)));
    }
    h.intrinsics().validate().map_err(bad)?;
    let pose = Pose::from_r2r(h.position, h.rotation)
        .ok_or_else(|| bad("the pose is not finite or its rotation is degenerate".into()))?;
    if payload.len() != expected {
        return Err(MessageError::FramePayloadSize {
            width: h.width,
            height: h.height,
            expected,
            found: payload.len(),
        });
    }
    let n = h.width as usize * h.height as usize;
    Ok(FrameLayers {
        pose,
        rgb: &payload[..3 * n],
        depth: &payload[3 * n..5 * n],
        labels: (h.has_labels != 0).then(|| &payload[5 * n..]),
    })
}

/// Decodes and validates a camera frame ([`frame_layers`]).
pub fn read_frame_payload(h: &FrameHeader, payload: &[u8]) -> Result<CameraFrame, MessageError> {
    let layers = frame_layers(h, payload)?;
    let camera = h.intrinsics();
    let size_err = || MessageError::FramePayloadSize {
        width: h.width,
        height: h.height,
        expected: payload.len(),
        found: payload.len(),
    };
    let rgb = RgbImage::from_raw(h.width, h.height, layers.rgb.to_vec()).ok_or_else(size_err)?;
    let k = 1.0 / h.depth_scale as f32;
    let depth = layers
        .depth
        .chunks_exact(2)
        .map(|b| u16::from_le_bytes([b[0], b[1]]) as f32 * k)
        .collect();
    let labels = match layers.labels {
        Some(l) => Some(GrayImage::from_raw(h.width, h.height, l.to_vec()).ok_or_else(size_err)?),
        None => None,
    };
    Ok(CameraFrame {
        stamp_ns: h.stamp_ns,
        seq: h.seq,
        camera,
        frame: RgbdFrame {
            t: h.stamp_ns as f64 * 1e-9,
            rgb,
            depth,
            labels,
            pose: layers.pose,
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_camera_frame_round_trips_through_its_payload() {
        let camera = Intrinsics::from_hfov(4, 3, 90.0);
        let pose = Pose::from_yaw(1.0, 1.25, -2.0, 0.3);
        let rgb = RgbImage::from_fn(4, 3, |x, y| image::Rgb([x as u8, y as u8, 7]));
        let depth: Vec<f32> = (0..12).map(|i| i as f32 * 0.5).collect();
        let labels = GrayImage::from_fn(4, 3, |x, _| image::Luma([x as u8 + 1]));
        let view = FrameView {
            t: 42e-9,
            camera: &camera,
            pose: &pose,
            rgb: &rgb,
            depth: &depth,
            labels: Some(&labels),
        };
        let h = FrameHeader::new(&view, 9);
        let mut bytes = vec![0u8; h.payload_len().unwrap()];
        write_frame_payload(&view, &mut bytes);
        let f = read_frame_payload(&h, &bytes).unwrap();
        assert_eq!((f.seq, f.stamp_ns), (9, 42));
        assert_eq!(f.camera, camera);
        let f = f.frame;
        assert_eq!(f.rgb, rgb);
        assert_eq!(f.labels.unwrap(), labels);
        assert!(f
            .depth
            .iter()
            .zip(&depth)
            .all(|(a, b)| (a - b).abs() < 1e-3));
        assert!((f.pose.position - pose.position).norm() < 1e-12);
        let err = read_frame_payload(&h, &bytes[1..]).unwrap_err().to_string();
        assert!(err.contains("4×3") && err.contains("needs 72"), "{err}");
    }

    #[test]
    fn headers_that_lie_about_their_size_are_refused() {
        let mut h = FrameHeader {
            fx: 100.0,
            fy: 100.0,
            cx: 2.0,
            cy: 1.5,
            depth_scale: 5000.0,
            rotation: [0.0, 0.0, 0.0, 1.0],
            width: u32::MAX,
            height: u32::MAX,
            ..Default::default()
        };
        assert!(read_frame_payload(&h, &[]).is_err());
        h.width = 4;
        h.height = 3;
        h.has_labels = 7;
        assert!(read_frame_payload(&h, &[0; 72]).is_err());
        h.has_labels = 1;
        h.rotation = [f64::NAN; 4];
        let e = read_frame_payload(&h, &[0; 72]).unwrap_err().to_string();
        assert!(e.contains("pose"), "{e}");
    }
}
