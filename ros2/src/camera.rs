//! An RGB-D camera over ROS 2 as the loop's camera frames: the calibration from
//! `CameraInfo`, and a colour image with the depth image registered to it, paired by stamp.
//! Each image is checked on arrival (encoding, size against the calibration, row stride,
//! enough bytes, a frame id) before a pixel is read, and a pair is turned into what the live
//! mapper takes (RGB bytes, depth in metres) in buffers made once for the camera's size.
//! Where the frame was taken is the caller's: TF and the odometry at the frame's stamp.

use crate::stamp::ros_ns;
use image::RgbImage;
use navone_ipc::messages::MAX_FRAME_SIDE;
use navone_recording::ros_msgs::{CameraInfo, Image, Time};
use navone_rgbd::{FrameView, Intrinsics};
use navone_runtime::Pose;
use thiserror::Error;

/// Depth on the loop's wire is `u16` per this many per metre: millimetres, as `16UC1` has
/// them, up to 65 m.
const DEPTH_SCALE: f64 = 1000.0;

#[derive(Debug, Error, PartialEq)]
pub enum CameraError {
    #[error("{what}: encoding {found:?}; expected {expected}")]
    Encoding {
        what: &'static str,
        found: String,
        expected: &'static str,
    },
    #[error("{what}: {width}×{height}, but camera_info says {cal_width}×{cal_height} (is the depth registered to the colour image?)")]
    Size {
        what: &'static str,
        width: u32,
        height: u32,
        cal_width: u32,
        cal_height: u32,
    },
    #[error(
        "{what}: {len} bytes for {height} rows of step {step} ({width} pixels of {bytes} bytes)"
    )]
    Layout {
        what: &'static str,
        len: usize,
        height: u32,
        step: u32,
        width: u32,
        bytes: usize,
    },
    #[error("{what}: no frame_id, so its pose cannot be looked up in TF")]
    NoFrame { what: &'static str },
    #[error("camera_info: {0}")]
    Calibration(String),
}

/// A colour and a depth image that make one frame, converted into the buffers.
#[derive(Debug, Clone, PartialEq)]
pub struct Pair {
    /// The colour image's stamp.
    pub stamp: Time,
    /// Its optical frame, whose pose TF gives.
    pub frame_id: String,
}

pub struct CameraInput {
    max_pair_dt_ns: u64,
    min_period_ns: u64,
    camera: Option<Intrinsics>,
    colour: Option<Image>,
    depth: Option<Image>,
    /// The stamp of the last frame made.
    last_ns: Option<u64>,
    rgb: RgbImage,
    depth_m: Vec<f32>,
    said_distortion: bool,
}

impl CameraInput {
    pub fn new(max_pair_dt_s: f64, max_rate_hz: f64) -> Self {
        Self {
            max_pair_dt_ns: (max_pair_dt_s * 1e9) as u64,
            // A fifth of a period's slack, so that a camera at the rate itself (whose
            // stamps jitter) keeps every frame.
            min_period_ns: (0.8e9 / max_rate_hz) as u64,
            camera: None,
            colour: None,
            depth: None,
            last_ns: None,
            rgb: RgbImage::new(0, 0),
            depth_m: Vec::new(),
            said_distortion: false,
        }
    }

    /// The calibration, once one has come.
    pub fn intrinsics(&self) -> Option<&Intrinsics> {
        self.camera.as_ref()
    }

    /// Takes a calibration; the buffers are made anew only when the size changes.
    pub fn info(&mut self, m: &CameraInfo) -> Result<(), CameraError> {
        let bad = |p: String| Err(CameraError::Calibration(p));
        let side = 1..=MAX_FRAME_SIDE;
        if !(side.contains(&m.width) && side.contains(&m.height)) {
            return bad(format!(
                "{}×{} pixels; expected sides of 1 to {MAX_FRAME_SIDE}",
                m.width, m.height
            ));
        }
        let k = &m.k;
        let (fx, fy, cx, cy) = (k[0], k[4], k[2], k[5]);
        if !(k.iter().all(|v| v.is_finite()) && fx > 0.0 && fy > 0.0) {
            return bad(format!(
                "k = {k:?}; expected a pinhole matrix with positive focal lengths"
            ));
        }
        if !self.said_distortion && m.d.iter().any(|d| *d != 0.0) {
            tracing::warn!(
                "ros2: the camera's images carry distortion ({} {:?}); the mapper takes them as \
                 pinhole: give it the rectified images (image_rect)",
                m.distortion_model,
                m.d
            );
            self.said_distortion = true;
        }
        let camera = Intrinsics {
            width: m.width,
            height: m.height,
            fx,
            fy,
            cx,
            cy,
            depth_scale: DEPTH_SCALE,
        };
        if self.rgb.dimensions() != (m.width, m.height) {
            self.rgb = RgbImage::new(m.width, m.height);
            self.depth_m = vec![0.0; (m.width * m.height) as usize];
            self.colour = None;
            self.depth = None;
        }
        self.camera = Some(camera);
        Ok(())
    }

    /// Takes a colour image (dropped while there is no calibration to judge it by).
    pub fn colour(&mut self, m: Image) -> Result<(), CameraError> {
        let Some(cam) = self.camera else {
            return Ok(());
        };
        let what = "colour image";
        if !matches!(m.encoding.as_str(), "rgb8" | "bgr8") {
            return Err(CameraError::Encoding {
                what,
                found: m.encoding,
                expected: "rgb8 or bgr8",
            });
        }
        check(what, &m, &cam, 3)?;
        if m.header.frame_id.is_empty() {
            return Err(CameraError::NoFrame { what });
        }
        self.colour = Some(m);
        Ok(())
    }

    /// Takes a depth image registered to the colour image.
    pub fn depth(&mut self, m: Image) -> Result<(), CameraError> {
        let Some(cam) = self.camera else {
            return Ok(());
        };
        let what = "depth image";
        let bytes = match m.encoding.as_str() {
            "16UC1" | "mono16" => 2,
            "32FC1" => 4,
            _ => {
                return Err(CameraError::Encoding {
                    what,
                    found: m.encoding,
                    expected: "16UC1 (mm) or 32FC1 (m)",
                })
            }
        };
        check(what, &m, &cam, bytes)?;
        self.depth = Some(m);
        Ok(())
    }

    /// A colour and a depth image whose stamps agree, converted into the buffers (then
    /// [`CameraInput::view`] is the frame). Of two that do not agree the older is dropped;
    /// a pair closer after the last frame than the rate allows is dropped whole.
    pub fn pair(&mut self) -> Option<Pair> {
        let (c, d) = (self.colour.as_ref()?, self.depth.as_ref()?);
        let (tc, td) = (ros_ns(c.header.stamp), ros_ns(d.header.stamp));
        if tc.abs_diff(td) > self.max_pair_dt_ns {
            match tc < td {
                true => self.colour = None,
                false => self.depth = None,
            }
            return None;
        }
        let (c, d) = (self.colour.take()?, self.depth.take()?);
        if self
            .last_ns
            .is_some_and(|t| tc.saturating_sub(t) < self.min_period_ns)
        {
            return None;
        }
        self.last_ns = Some(tc);
        self.convert(&c, &d);
        Some(Pair {
            stamp: c.header.stamp,
            frame_id: c.header.frame_id,
        })
    }

    /// The frame last paired, taken at `t` (monotonic s) from `pose` (the optical frame in
    /// the loop's world).
    pub fn view<'a>(&'a self, t: f64, pose: &'a Pose) -> Option<FrameView<'a>> {
        Some(FrameView {
            t,
            camera: self.camera.as_ref()?,
            pose,
            rgb: &self.rgb,
            depth: &self.depth_m,
            labels: None,
        })
    }

    fn convert(&mut self, colour: &Image, depth: &Image) {
        let w = self.rgb.width() as usize;
        let bgr = colour.encoding == "bgr8";
        let rows = colour.data.chunks(colour.step as usize);
        for (out, row) in self.rgb.chunks_exact_mut(3 * w).zip(rows) {
            out.copy_from_slice(&row[..3 * w]);
            if bgr {
                out.chunks_exact_mut(3).for_each(|p| p.swap(0, 2));
            }
        }
        let be = depth.is_bigendian != 0;
        let rows = depth.data.chunks(depth.step as usize);
        for (out, row) in self.depth_m.chunks_exact_mut(w).zip(rows) {
            match depth.encoding.as_str() {
                "32FC1" => {
                    for (o, b) in out.iter_mut().zip(row.chunks_exact(4)) {
                        let b = [b[0], b[1], b[2], b[3]];
                        let m = if be {
                            f32::from_be_bytes(b)
                        } else {
                            f32::from_le_bytes(b)
                        };
                        *o = if m.is_finite() && m > 0.0 { m } else { 0.0 };
                    }
                }
                _ => {
                    for (o, b) in out.iter_mut().zip(row.chunks_exact(2)) {
                        let b = [b[0], b[1]];
                        let mm = if be {
                            u16::from_be_bytes(b)
                        } else {
                            u16::from_le_bytes(b)
                        };
                        *o = mm as f32 * 1e-3;
                    }
                }
            }
        }
    }
}

/// An image's size against the calibration, and its bytes against its rows.
fn check(what: &'static str, m: &Image, cam: &Intrinsics, bytes: usize) -> Result<(), CameraError> {
    if (m.width, m.height) != (cam.width, cam.height) {
        return Err(CameraError::Size {
            what,
            width: m.width,
            height: m.height,
            cal_width: cam.width,
            cal_height: cam.height,
        });
    }
    let row = m.width as usize * bytes;
    let need = (m.step as usize)
        .checked_mul(m.height as usize - 1)
        .and_then(|n| n.checked_add(row));
    if (m.step as usize) < row || need.is_none_or(|n| m.data.len() < n) {
        return Err(CameraError::Layout {
            what,
            len: m.data.len(),
            height: m.height,
            step: m.step,
            width: m.width,
            bytes,
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use navone_recording::ros_msgs::Header;

    fn info(w: u32, h: u32) -> CameraInfo {
        CameraInfo {
            header: Header::default(),
            height: h,
            width: w,
            distortion_model: "plumb_bob".into(),
            d: vec![0.0; 5],
            k: [100.0, 0.0, 1.5, 0.0, 90.0, 1.0, 0.0, 0.0, 1.0],
            r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            p: [0.0; 12],
            binning_x: 0,
            binning_y: 0,
            roi: Default::default(),
        }
    }

    fn image(enc: &str, w: u32, h: u32, step: u32, data: Vec<u8>, ms: u32) -> Image {
        Image {
            header: Header {
                stamp: Time {
                    sec: 100,
                    nanosec: ms * 1_000_000,
                },
                frame_id: "camera_color_optical_frame".into(),
            },
            height: h,
            width: w,
            encoding: enc.into(),
            is_bigendian: 0,
            step,
            data,
        }
    }

    /// A 4×2 colour image, each row padded to 16 bytes: pixel (r, c) is (10r + c, 1, 2).
    fn bgr(ms: u32) -> Image {
        let mut data = vec![0xee; 32];
        for r in 0..2 {
            for c in 0..4 {
                let i = 16 * r + 3 * c;
                data[i..i + 3].copy_from_slice(&[2, 1, (10 * r + c) as u8]);
            }
        }
        image("bgr8", 4, 2, 16, data, ms)
    }

    #[test]
    fn bgr_rows_with_padding_and_big_endian_millimetres_convert() {
        let mut cam = CameraInput::new(0.02, 10.0);
        // Before a calibration, images are dropped without a word.
        assert_eq!(cam.colour(bgr(0)), Ok(()));
        assert_eq!(cam.pair(), None);
        cam.info(&info(4, 2)).unwrap();
        cam.colour(bgr(0)).unwrap();
        let mm: Vec<u8> = (0..8u16).flat_map(|i| (1000 + i).to_be_bytes()).collect();
        let mut depth = image("16UC1", 4, 2, 8, mm, 5);
        depth.is_bigendian = 1;
        cam.depth(depth).unwrap();
        let pair = cam.pair().unwrap();
        assert_eq!(pair.frame_id, "camera_color_optical_frame");
        assert_eq!(pair.stamp.nanosec, 0);
        let pose = Pose::from_yaw(0.0, 0.0, 0.0, 0.0);
        let f = cam.view(1.0, &pose).unwrap();
        assert_eq!(f.rgb.get_pixel(3, 1).0, [13, 1, 2]);
        assert_eq!(f.rgb.get_pixel(0, 0).0, [0, 1, 2]);
        assert!((f.depth[7] - 1.007).abs() < 1e-6, "{:?}", f.depth);
        assert_eq!((f.camera.fx, f.camera.cy), (100.0, 1.0));
        assert!(f.labels.is_none());
    }

    #[test]
    fn metres_as_floats_keep_no_reading_as_zero() {
        let mut cam = CameraInput::new(0.02, 10.0);
        cam.info(&info(2, 1)).unwrap();
        cam.colour(image("rgb8", 2, 1, 6, vec![9; 6], 0)).unwrap();
        let m: Vec<u8> = [2.5f32, f32::NAN]
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        cam.depth(image("32FC1", 2, 1, 8, m, 0)).unwrap();
        cam.pair().unwrap();
        let pose = Pose::from_yaw(0.0, 0.0, 0.0, 0.0);
        assert_eq!(cam.view(0.0, &pose).unwrap().depth, &[2.5, 0.0]);
    }

    #[test]
    fn images_pair_by_stamp_and_at_most_at_the_rate() {
        let mut cam = CameraInput::new(0.02, 10.0);
        cam.info(&info(4, 2)).unwrap();
        let depth = |ms| image("16UC1", 4, 2, 8, vec![0; 16], ms);
        // Depth 50 ms after the colour: the colour is older and goes.
        cam.colour(bgr(0)).unwrap();
        cam.depth(depth(50)).unwrap();
        assert_eq!(cam.pair(), None);
        cam.colour(bgr(40)).unwrap();
        assert_eq!(cam.pair().unwrap().stamp.nanosec, 40_000_000);
        // 60 ms later: within 0.8 / 10 Hz of the last frame, dropped whole.
        cam.colour(bgr(100)).unwrap();
        cam.depth(depth(100)).unwrap();
        assert_eq!(cam.pair(), None);
        assert_eq!(cam.pair(), None, "both images went");
        cam.colour(bgr(150)).unwrap();
        cam.depth(depth(150)).unwrap();
        assert!(cam.pair().is_some());
    }

    #[test]
    fn bad_images_and_calibrations_are_refused_naming_what_is_wrong() {
        let mut cam = CameraInput::new(0.02, 10.0);
        let mut k = info(4, 2);
        k.k[0] = 0.0;
        assert!(cam
            .info(&k)
            .unwrap_err()
            .to_string()
            .contains("positive focal"));
        assert!(cam.info(&info(0, 2)).is_err());
        cam.info(&info(4, 2)).unwrap();
        let e = cam
            .colour(image("rgba8", 4, 2, 16, vec![0; 32], 0))
            .unwrap_err();
        assert!(e.to_string().contains("rgb8 or bgr8"), "{e}");
        let e = cam
            .depth(image("16UC1", 8, 4, 16, vec![0; 64], 0))
            .unwrap_err();
        assert!(
            e.to_string().contains("8×4, but camera_info says 4×2"),
            "{e}"
        );
        // One byte short of the last row; a step shorter than a row.
        let e = cam
            .colour(image("rgb8", 4, 2, 12, vec![0; 23], 0))
            .unwrap_err();
        assert!(matches!(e, CameraError::Layout { len: 23, .. }), "{e}");
        assert!(cam.depth(image("16UC1", 4, 2, 6, vec![0; 16], 0)).is_err());
        let mut unframed = bgr(0);
        unframed.header.frame_id.clear();
        assert_eq!(
            cam.colour(unframed),
            Err(CameraError::NoFrame {
                what: "colour image"
            })
        );
    }
}
