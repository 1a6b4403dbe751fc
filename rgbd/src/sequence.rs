//! Posed RGB-D sequences in the TUM RGB-D layout: `rgb.txt`, `depth.txt` (`timestamp file`
//! per line) and `groundtruth.txt` (`timestamp tx ty tz qx qy qz qw`, the camera's pose in
//! the world, optical axes x right, y down, z forward), 16-bit depth PNGs scaled by
//! `depth_scale` (5000 in TUM), the pinhole intrinsics in `camera.ron`, and optionally a
//! `sem/` folder of per-pixel label PNGs named like the RGB files. The renderer writes it;
//! the mapper reads it, and real TUM recordings load through the same path.

use crate::tum::{parse_trajectory, StampedPose, TumError};
use image::{DynamicImage, GrayImage, ImageBuffer, ImageFormat, Luma, RgbImage};
use nalgebra::Vector3;
use navone_runtime::atomic_file::write_atomic_with;
use navone_runtime::geometry::Pose;
use navone_runtime::ron_file::{read_ron, write_ron, RonFileError};
use serde::{Deserialize, Serialize};
use std::io::{self, Write};
use std::path::{Path, PathBuf};
use thiserror::Error;

pub const RGB_LIST: &str = "rgb.txt";
pub const DEPTH_LIST: &str = "depth.txt";
pub const GROUNDTRUTH: &str = "groundtruth.txt";
pub const CAMERA_FILE: &str = "camera.ron";
pub const SEM_DIR: &str = "sem";
/// TUM RGB-D's depth PNG scale: a value of 5000 is one metre.
pub const TUM_DEPTH_SCALE: f64 = 5000.0;

#[derive(Debug, Error)]
pub enum RgbdError {
    #[error("cannot read {path}: {source}")]
    Io { path: PathBuf, source: io::Error },
    #[error("{path}:{line}: {problem}")]
    Line {
        path: PathBuf,
        line: usize,
        problem: String,
    },
    #[error("{path}: lists no frames")]
    Empty { path: PathBuf },
    #[error("{path}:{line}: {file} does not exist")]
    Missing {
        path: PathBuf,
        line: usize,
        file: PathBuf,
    },
    #[error(
        "{path}:{line}: the frame at t = {t:.6} s has no match in {other} within {max_dt} s \
         (mismatched timestamp lists; pass --skip-unmatched to drop such frames)"
    )]
    Unmatched {
        path: PathBuf,
        line: usize,
        t: f64,
        other: PathBuf,
        max_dt: f64,
    },
    #[error("{path}: {problem}")]
    Image { path: PathBuf, problem: String },
    #[error(transparent)]
    Camera(#[from] RonFileError),
    #[error("{path}: {problem}")]
    BadCamera { path: PathBuf, problem: String },
    #[error(transparent)]
    Trajectory(#[from] TumError),
}

/// Pinhole intrinsics; pixel centres sit at integer coordinates (OpenCV convention).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Intrinsics {
    pub width: u32,
    pub height: u32,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    /// Depth PNG value per metre.
    #[serde(default = "default_depth_scale")]
    pub depth_scale: f64,
}

fn default_depth_scale() -> f64 {
    TUM_DEPTH_SCALE
}

impl Intrinsics {
    /// Square pixels, principal point at the image centre, `hfov_deg` horizontal field of view.
    pub fn from_hfov(width: u32, height: u32, hfov_deg: f64) -> Self {
        let f = width as f64 / 2.0 / (hfov_deg.to_radians() / 2.0).tan();
        Self {
            width,
            height,
            fx: f,
            fy: f,
            cx: (width as f64 - 1.0) / 2.0,
            cy: (height as f64 - 1.0) / 2.0,
            depth_scale: TUM_DEPTH_SCALE,
        }
    }

    /// The optical-frame direction of pixel `(u, v)`, scaled so that its z is 1 (so a depth
    /// `d` gives the point `d · ray`).
    pub fn ray(&self, u: f64, v: f64) -> Vector3<f64> {
        Vector3::new((u - self.cx) / self.fx, (v - self.cy) / self.fy, 1.0)
    }

    /// Projects an optical-frame point to continuous pixel coordinates; `None` behind the
    /// camera.
    pub fn project(&self, p: &Vector3<f64>) -> Option<(f64, f64)> {
        (p.z > 1e-9).then(|| (self.fx * p.x / p.z + self.cx, self.fy * p.y / p.z + self.cy))
    }

    pub fn validate(&self) -> Result<(), String> {
        if self.width == 0 || self.height == 0 {
            return Err(format!(
                "image size {}×{} is empty",
                self.width, self.height
            ));
        }
        for (name, v) in [
            ("fx", self.fx),
            ("fy", self.fy),
            ("depth_scale", self.depth_scale),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{name} = {v}; expected a positive number"));
            }
        }
        if !(self.cx.is_finite() && self.cy.is_finite()) {
            return Err("cx / cy must be finite".into());
        }
        Ok(())
    }

    pub fn load(dir: &Path) -> Result<Self, RgbdError> {
        let path = dir.join(CAMERA_FILE);
        let cam: Intrinsics = read_ron(&path)?;
        cam.validate()
            .map_err(|problem| RgbdError::BadCamera { path, problem })?;
        Ok(cam)
    }
}

/// One line of `rgb.txt` / `depth.txt`.
#[derive(Debug, Clone, PartialEq)]
struct ListEntry {
    t: f64,
    file: PathBuf,
    line: usize,
}

fn read_text(path: &Path) -> Result<String, RgbdError> {
    std::fs::read_to_string(path).map_err(|source| RgbdError::Io {
        path: path.into(),
        source,
    })
}

fn parse_list(text: &str, path: &Path) -> Result<Vec<ListEntry>, RgbdError> {
    let mut out: Vec<ListEntry> = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let bad = |problem: String| RgbdError::Line {
            path: path.into(),
            line: i + 1,
            problem,
        };
        let mut fields = line.split_whitespace();
        let (Some(t), Some(file), None) = (fields.next(), fields.next(), fields.next()) else {
            return Err(bad("expected two fields: timestamp file".into()));
        };
        let t: f64 = t
            .parse()
            .ok()
            .filter(|t: &f64| t.is_finite())
            .ok_or_else(|| bad(format!("timestamp {t:?} is not a number")))?;
        if out.last().is_some_and(|p| t < p.t) {
            return Err(bad(format!("timestamp {t} is before the previous line's")));
        }
        out.push(ListEntry {
            t,
            file: file.into(),
            line: i + 1,
        });
    }
    if out.is_empty() {
        return Err(RgbdError::Empty { path: path.into() });
    }
    Ok(out)
}

/// The index of the entry nearest in time to `t`, if within `max_dt`.
fn nearest(entries: &[ListEntry], t: f64, max_dt: f64) -> Option<usize> {
    let i = entries.partition_point(|e| e.t < t);
    [i.checked_sub(1), (i < entries.len()).then_some(i)]
        .into_iter()
        .flatten()
        .min_by(|&a, &b| {
            (entries[a].t - t)
                .abs()
                .total_cmp(&(entries[b].t - t).abs())
        })
        .filter(|&j| (entries[j].t - t).abs() <= max_dt)
}

/// The pose at `t`, interpolated (linear position, slerp rotation) between the bracketing
/// samples; `None` more than `max_dt` outside the trajectory.
pub fn pose_at(traj: &[StampedPose], t: f64, max_dt: f64) -> Option<Pose> {
    let (first, last) = (traj.first()?, traj.last()?);
    if t <= first.t {
        return (first.t - t <= max_dt).then_some(first.pose);
    }
    if t >= last.t {
        return (t - last.t <= max_dt).then_some(last.pose);
    }
    let i = traj.partition_point(|s| s.t <= t);
    let (a, b) = (&traj[i - 1], &traj[i]);
    let span = b.t - a.t;
    let w = if span > 0.0 { (t - a.t) / span } else { 0.0 };
    Some(Pose {
        position: a.pose.position.lerp(&b.pose.position, w),
        rotation: a.pose.rotation.slerp(&b.pose.rotation, w),
    })
}

/// How frames are associated across the three lists.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Association {
    /// Largest time difference between a depth image and its RGB image or pose, s (TUM's
    /// `associate.py` uses 0.02).
    pub max_dt: f64,
    /// Drop depth images without a match (with a warning) instead of refusing the sequence.
    pub skip_unmatched: bool,
}

impl Default for Association {
    fn default() -> Self {
        Self {
            max_dt: 0.02,
            skip_unmatched: false,
        }
    }
}

/// One associated frame of a sequence (files checked to exist).
#[derive(Debug, Clone, PartialEq)]
pub struct FrameRecord {
    pub t: f64,
    pub rgb: PathBuf,
    pub depth: PathBuf,
    pub sem: Option<PathBuf>,
    /// Camera pose in the world (optical axes).
    pub pose: Pose,
}

/// A loaded frame: RGB, depth in metres (0 where the sensor gave no reading), optional
/// labels, and the camera pose.
#[derive(Debug, Clone)]
pub struct RgbdFrame {
    pub t: f64,
    pub rgb: RgbImage,
    pub depth: Vec<f32>,
    pub labels: Option<GrayImage>,
    pub pose: Pose,
}

impl RgbdFrame {
    /// The frame borrowed together with the camera that took it.
    pub fn view<'a>(&'a self, camera: &'a Intrinsics) -> FrameView<'a> {
        FrameView {
            t: self.t,
            camera,
            pose: &self.pose,
            rgb: &self.rgb,
            depth: &self.depth,
            labels: self.labels.as_ref(),
        }
    }
}

/// A posed RGB-D frame, borrowed: what the mapper integrates and the camera channel
/// carries.
#[derive(Debug, Clone, Copy)]
pub struct FrameView<'a> {
    /// Seconds.
    pub t: f64,
    pub camera: &'a Intrinsics,
    /// Camera pose in the world (optical axes).
    pub pose: &'a Pose,
    pub rgb: &'a RgbImage,
    /// Metres, row-major; 0 or non-finite = no reading.
    pub depth: &'a [f32],
    pub labels: Option<&'a GrayImage>,
}

/// An opened sequence folder.
#[derive(Debug, Clone)]
pub struct Sequence {
    pub dir: PathBuf,
    pub camera: Intrinsics,
    pub frames: Vec<FrameRecord>,
}

impl Sequence {
    /// Reads the camera and the three lists, associates every depth image with an RGB image
    /// and a pose, and checks that every listed file exists.
    pub fn open(dir: &Path, assoc: Association) -> Result<Self, RgbdError> {
        let camera = Intrinsics::load(dir)?;
        let rgb_path = dir.join(RGB_LIST);
        let depth_path = dir.join(DEPTH_LIST);
        let gt_path = dir.join(GROUNDTRUTH);
        let rgb = parse_list(&read_text(&rgb_path)?, &rgb_path)?;
        let depth = parse_list(&read_text(&depth_path)?, &depth_path)?;
        let traj = parse_trajectory(&read_text(&gt_path)?, &gt_path)?;
        let exists = |list: &Path, e: &ListEntry| {
            let file = dir.join(&e.file);
            if file.is_file() {
                Ok(file)
            } else {
                Err(RgbdError::Missing {
                    path: list.into(),
                    line: e.line,
                    file,
                })
            }
        };
        let mut frames = Vec::with_capacity(depth.len());
        for d in &depth {
            let unmatched = |other: &Path| RgbdError::Unmatched {
                path: depth_path.clone(),
                line: d.line,
                t: d.t,
                other: other.into(),
                max_dt: assoc.max_dt,
            };
            let matched = nearest(&rgb, d.t, assoc.max_dt)
                .ok_or_else(|| unmatched(&rgb_path))
                .and_then(|i| {
                    let pose =
                        pose_at(&traj, d.t, assoc.max_dt).ok_or_else(|| unmatched(&gt_path))?;
                    Ok((&rgb[i], pose))
                });
            let (r, pose) = match matched {
                Ok(m) => m,
                Err(e) if assoc.skip_unmatched => {
                    tracing::warn!("skipping a frame: {e}");
                    continue;
                }
                Err(e) => return Err(e),
            };
            let rgb_file = exists(&rgb_path, r)?;
            let sem = rgb_file
                .file_name()
                .map(|n| dir.join(SEM_DIR).join(n))
                .filter(|p| p.is_file());
            frames.push(FrameRecord {
                t: d.t,
                rgb: rgb_file,
                depth: exists(&depth_path, d)?,
                sem,
                pose,
            });
        }
        if frames.is_empty() {
            return Err(RgbdError::Empty { path: depth_path });
        }
        Ok(Self {
            dir: dir.into(),
            camera,
            frames,
        })
    }

    /// Loads frame `i`, checking every image's size against the camera.
    pub fn load(&self, i: usize) -> Result<RgbdFrame, RgbdError> {
        let rec = &self.frames[i];
        let cam = &self.camera;
        let rgb = read_image(&rec.rgb, cam)?.into_rgb8();
        let depth = match read_image(&rec.depth, cam)? {
            DynamicImage::ImageLuma16(d) => {
                let k = 1.0 / cam.depth_scale as f32;
                d.into_raw().into_iter().map(|v| v as f32 * k).collect()
            }
            other => {
                return Err(RgbdError::Image {
                    path: rec.depth.clone(),
                    problem: format!("is {:?}; expected 16-bit greyscale depth", other.color()),
                })
            }
        };
        let labels = match &rec.sem {
            Some(p) => match read_image(p, cam)? {
                DynamicImage::ImageLuma8(l) => Some(l),
                other => {
                    return Err(RgbdError::Image {
                        path: p.clone(),
                        problem: format!("is {:?}; expected 8-bit greyscale labels", other.color()),
                    })
                }
            },
            None => None,
        };
        Ok(RgbdFrame {
            t: rec.t,
            rgb,
            depth,
            labels,
            pose: rec.pose,
        })
    }
}

fn read_image(path: &Path, cam: &Intrinsics) -> Result<DynamicImage, RgbdError> {
    let bytes = std::fs::read(path).map_err(|source| RgbdError::Io {
        path: path.into(),
        source,
    })?;
    let img = image::load_from_memory_with_format(&bytes, ImageFormat::Png).map_err(|e| {
        RgbdError::Image {
            path: path.into(),
            problem: format!("not a readable PNG: {e}"),
        }
    })?;
    if (img.width(), img.height()) != (cam.width, cam.height) {
        return Err(RgbdError::Image {
            path: path.into(),
            problem: format!(
                "is {}×{}; the camera ({CAMERA_FILE}) is {}×{}",
                img.width(),
                img.height(),
                cam.width,
                cam.height
            ),
        });
    }
    Ok(img)
}

/// Writes a sequence frame by frame; the lists are written (atomically) by `finish`, so an
/// interrupted writer leaves no half-listed sequence.
pub struct SequenceWriter {
    dir: PathBuf,
    camera: Intrinsics,
    rgb: String,
    depth: String,
    groundtruth: String,
}

fn io_err(path: &Path) -> impl FnOnce(io::Error) -> RgbdError + '_ {
    move |source| RgbdError::Io {
        path: path.into(),
        source,
    }
}

fn save_png(path: &Path, img: DynamicImage) -> Result<(), RgbdError> {
    write_atomic_with(path, |w| {
        img.write_to(w, ImageFormat::Png).map_err(io::Error::other)
    })
    .map_err(io_err(path))
}

impl SequenceWriter {
    pub fn create(dir: &Path, camera: Intrinsics) -> Result<Self, RgbdError> {
        for sub in ["rgb", "depth", SEM_DIR] {
            let p = dir.join(sub);
            std::fs::create_dir_all(&p).map_err(io_err(&p))?;
        }
        write_ron(&dir.join(CAMERA_FILE), &camera)?;
        let header = |what: &str| format!("# {what}\n# timestamp filename\n");
        Ok(Self {
            dir: dir.into(),
            camera,
            rgb: header("color images"),
            depth: header("depth maps"),
            groundtruth: "# ground truth trajectory\n# timestamp tx ty tz qx qy qz qw\n".into(),
        })
    }

    /// Writes one frame; `depth` in metres (0 = no reading), row-major.
    pub fn write(
        &mut self,
        t: f64,
        rgb: &RgbImage,
        depth: &[f32],
        sem: Option<&GrayImage>,
        pose: &Pose,
    ) -> Result<(), RgbdError> {
        let cam = self.camera;
        let name = format!("{t:.6}.png");
        save_png(&self.dir.join("rgb").join(&name), rgb.clone().into())?;
        let scale = cam.depth_scale as f32;
        let raw: Vec<u16> = depth
            .iter()
            .map(|&d| (d * scale).round().clamp(0.0, u16::MAX as f32) as u16)
            .collect();
        let d16: ImageBuffer<Luma<u16>, Vec<u16>> =
            ImageBuffer::from_raw(cam.width, cam.height, raw).ok_or_else(|| RgbdError::Image {
                path: self.dir.join("depth").join(&name),
                problem: format!(
                    "{} depth values for a {}×{} camera",
                    depth.len(),
                    cam.width,
                    cam.height
                ),
            })?;
        save_png(&self.dir.join("depth").join(&name), d16.into())?;
        if let Some(sem) = sem {
            save_png(&self.dir.join(SEM_DIR).join(&name), sem.clone().into())?;
        }
        let p = pose.position;
        let q = pose.rotation_xyzw();
        self.rgb += &format!("{t:.6} rgb/{name}\n");
        self.depth += &format!("{t:.6} depth/{name}\n");
        self.groundtruth += &format!(
            "{t:.6} {:.6} {:.6} {:.6} {:.8} {:.8} {:.8} {:.8}\n",
            p.x, p.y, p.z, q[0], q[1], q[2], q[3]
        );
        Ok(())
    }

    pub fn finish(self) -> Result<(), RgbdError> {
        for (file, text) in [
            (RGB_LIST, &self.rgb),
            (DEPTH_LIST, &self.depth),
            (GROUNDTRUTH, &self.groundtruth),
        ] {
            let path = self.dir.join(file);
            write_atomic_with(&path, |w| w.write_all(text.as_bytes())).map_err(io_err(&path))?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write_sequence(dir: &Path, n: usize) {
        let cam = Intrinsics::from_hfov(8, 6, 90.0);
        let mut w = SequenceWriter::create(dir, cam).unwrap();
        for i in 0..n {
            let rgb = RgbImage::from_pixel(8, 6, image::Rgb([i as u8, 2, 3]));
            let depth = vec![1.5f32; 48];
            let sem = GrayImage::from_pixel(8, 6, Luma([2]));
            let pose = Pose::from_yaw(i as f64, 1.25, 0.0, 0.1 * i as f64);
            w.write(i as f64 * 0.1, &rgb, &depth, Some(&sem), &pose)
                .unwrap();
        }
        w.finish().unwrap();
    }

    #[test]
    fn written_sequence_reads_back() {
        let dir = tempfile::tempdir().unwrap();
        write_sequence(dir.path(), 3);
        let seq = Sequence::open(dir.path(), Association::default()).unwrap();
        assert_eq!(seq.frames.len(), 3);
        let f = seq.load(2).unwrap();
        assert_eq!(f.rgb.get_pixel(0, 0).0, [2, 2, 3]);
        assert!(f.depth.iter().all(|&d| (d - 1.5).abs() < 1e-3));
        assert_eq!(f.labels.unwrap().get_pixel(3, 3).0, [2]);
        assert!((f.pose.position.x - 2.0).abs() < 1e-6);
    }

    #[test]
    fn a_missing_depth_file_is_named() {
        let dir = tempfile::tempdir().unwrap();
        write_sequence(dir.path(), 3);
        std::fs::remove_file(dir.path().join("depth/0.100000.png")).unwrap();
        let err = Sequence::open(dir.path(), Association::default())
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("depth.txt:4") && err.contains("0.100000.png"),
            "{err}"
        );
        assert!(err.contains("does not exist"), "{err}");
    }

    #[test]
    fn mismatched_timestamp_lists_are_refused_or_skipped() {
        let dir = tempfile::tempdir().unwrap();
        write_sequence(dir.path(), 3);
        let rgb = dir.path().join(RGB_LIST);
        let text = std::fs::read_to_string(&rgb).unwrap();
        // The RGB image of the middle frame now carries a timestamp 0.05 s off.
        std::fs::write(&rgb, text.replace("0.100000 rgb", "0.150000 rgb")).unwrap();
        let err = Sequence::open(dir.path(), Association::default())
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("depth.txt:4") && err.contains("t = 0.100000") && err.contains("rgb.txt"),
            "{err}"
        );
        let seq = Sequence::open(
            dir.path(),
            Association {
                skip_unmatched: true,
                ..Default::default()
            },
        )
        .unwrap();
        assert_eq!(seq.frames.len(), 2);
    }

    #[test]
    fn poses_are_interpolated_between_samples() {
        let traj: Vec<StampedPose> = (0..2)
            .map(|i| StampedPose {
                t: i as f64,
                pose: Pose::from_yaw(2.0 * i as f64, 0.0, 0.0, i as f64),
            })
            .collect();
        let p = pose_at(&traj, 0.25, 0.02).unwrap();
        assert!((p.position.x - 0.5).abs() < 1e-9);
        assert!((p.yaw() - 0.25).abs() < 1e-9);
        assert!(pose_at(&traj, 1.5, 0.02).is_none());
    }

    #[test]
    fn wrong_image_size_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        write_sequence(dir.path(), 1);
        let p = dir.path().join("rgb/0.000000.png");
        RgbImage::new(4, 4).save(&p).unwrap();
        let seq = Sequence::open(dir.path(), Association::default()).unwrap();
        let err = seq.load(0).unwrap_err().to_string();
        assert!(err.contains("is 4×4") && err.contains("8×6"), "{err}");
    }
}
