//! The egocentric pinhole camera: its pose on the robot (height, pitch) and a ray caster
//! through the house solid that writes RGB, metric z-depth and semantic labels. Surfaces
//! carry a fine value-noise texture on top of their map colour, so that the images hold
//! the kind of texture that stereo matching needs, while a cell's mean colour stays its
//! top-down colour.

use super::solid::{Solid, CEILING};
use crate::paint::noise;
use image::{GrayImage, RgbImage};
use nalgebra::{Rotation3, UnitQuaternion, Vector3};
use navone_rgbd::Intrinsics;
use navone_runtime::Pose;
use rayon::prelude::*;

/// Where the camera sits on the robot and what it sees.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraRig {
    pub intrinsics: Intrinsics,
    /// Height of the optical centre above the floor, m.
    pub height_m: f64,
    /// Downward tilt of the optical axis, degrees.
    pub pitch_deg: f64,
    /// Farthest surface the depth sensor reports, m (beyond: depth 0).
    pub max_range_m: f64,
}

impl CameraRig {
    /// The camera's pose in the world (optical axes: x right, y down, z forward) for a
    /// robot at `(x, z)` facing `yaw`.
    pub fn pose(&self, x: f64, z: f64, yaw: f64) -> Pose {
        let body = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), yaw);
        // Optical z is the body's forward (-z), optical y its down: a half turn about x, less
        // the pitch.
        let optical = UnitQuaternion::from_axis_angle(
            &Vector3::x_axis(),
            std::f64::consts::PI - self.pitch_deg.to_radians(),
        );
        Pose {
            position: Vector3::new(x, self.height_m, z),
            rotation: body * optical,
        }
    }
}

/// One rendered frame; buffers are reused from frame to frame.
pub struct View {
    pub rgb: RgbImage,
    /// Metric z-depth, row-major; 0 where nothing is within range.
    pub depth: Vec<f32>,
    pub labels: GrayImage,
}

impl View {
    pub fn new(cam: &Intrinsics) -> Self {
        Self {
            rgb: RgbImage::new(cam.width, cam.height),
            depth: vec![0.0; (cam.width * cam.height) as usize],
            labels: GrayImage::new(cam.width, cam.height),
        }
    }
}

struct Hit {
    t: f64,
    label: u8,
    color: [f32; 3],
}

/// Bilinear value noise on a lattice of `cell` metres.
fn value_noise(u: f64, v: f64, cell: f64, salt: u32) -> f32 {
    let (x, y) = (u / cell, v / cell);
    let (i, j) = (x.floor(), y.floor());
    let (fx, fy) = ((x - i) as f32, (y - j) as f32);
    let (i, j) = (i as i32, j as i32);
    let a = noise(i, j, salt) * (1.0 - fx) + noise(i + 1, j, salt) * fx;
    let b = noise(i, j + 1, salt) * (1.0 - fx) + noise(i + 1, j + 1, salt) * fx;
    a * (1.0 - fy) + b * fy
}

/// Weight of a texture octave with lattice `cell` seen with pixels `footprint` wide: whole
/// up to a quarter of a cell per pixel, gone from half a cell (it would alias), linear
/// between — what a camera's pixel area does, at the cost of one multiply.
fn octave_weight(footprint: f64, cell: f64) -> f32 {
    (2.0 - 4.0 * footprint / cell).clamp(0.0, 1.0) as f32
}

/// Brightness factor of the surface texture at surface coordinates `(u, v)` for pixels
/// `footprint` metres wide there; mean 1 at every distance.
fn texture(u: f64, v: f64, footprint: f64, salt: u32) -> f32 {
    let fine = octave_weight(footprint, 0.02);
    let coarse = octave_weight(footprint, 0.07);
    let octave = |w: f32, cell: f64, salt: u32| {
        if w > 0.0 {
            w * value_noise(u, v, cell, salt) + (1.0 - w) * 0.5
        } else {
            0.5
        }
    };
    0.8 + 0.25 * octave(fine, 0.02, salt) + 0.15 * octave(coarse, 0.07, salt ^ 0x5bd1)
}

fn surface(color: [u8; 3], shade: f32, u: f64, v: f64, footprint: f64, salt: u32) -> [f32; 3] {
    let k = shade * texture(u, v, footprint, salt);
    color.map(|c| c as f32 * k)
}

/// Casts one ray from `o` along `d` (any scale; the returned `t` is in units of `d`) through
/// the solid's cells (Amanatides–Woo traversal of the map grid), up to `max_t`; a pixel is
/// `pixel_per_t · t` metres wide where the ray lands.
fn trace(
    solid: &Solid,
    o: &Vector3<f64>,
    d: &Vector3<f64>,
    max_t: f64,
    pixel_per_t: f64,
) -> Option<Hit> {
    let tr = solid.map.transform();
    let s = tr.meters_per_pixel;
    let (x0, z0) = (tr.origin.x, tr.origin.y);
    let salt = solid.salt;
    let mut col = ((o.x - x0) / s).floor() as i64;
    let mut row = ((o.z - z0) / s).floor() as i64;
    let axis = |p: f64, start: f64, dir: f64, idx: i64| -> (i64, f64, f64) {
        if dir > 0.0 {
            (1, (start + (idx + 1) as f64 * s - p) / dir, s / dir)
        } else if dir < 0.0 {
            (-1, (start + idx as f64 * s - p) / dir, -s / dir)
        } else {
            (0, f64::INFINITY, f64::INFINITY)
        }
    };
    let (step_c, mut next_c, delta_c) = axis(o.x, x0, d.x, col);
    let (step_r, mut next_r, delta_r) = axis(o.z, z0, d.z, row);
    let mut t_enter = 0.0;
    // Which kind of face the ray entered the current cell through: 0 x-face, 1 z-face.
    let mut entered_x = true;
    let ceiling = solid.ceiling_m as f64;
    loop {
        let cell = solid.column(row, col)?;
        let t_exit = next_c.min(next_r).min(max_t);
        let h = cell.height as f64;
        let y_enter = o.y + d.y * t_enter;
        let y_exit = o.y + d.y * t_exit;
        if h > 0.0 && t_enter > 0.0 && y_enter <= h {
            let p = o + d * t_enter;
            let (u, shade) = if entered_x { (p.z, 0.85) } else { (p.x, 0.72) };
            return Some(Hit {
                t: t_enter,
                label: cell.label,
                color: surface(cell.color, shade, u, p.y, pixel_per_t * t_enter, salt),
            });
        }
        if d.y < 0.0 && y_exit <= h {
            let t = (h - o.y) / d.y;
            let p = o + d * t;
            return Some(Hit {
                t,
                label: cell.label,
                color: surface(cell.color, 1.0, p.x, p.z, pixel_per_t * t, salt),
            });
        }
        if d.y > 0.0 && y_exit >= ceiling {
            let t = (ceiling - o.y) / d.y;
            let p = o + d * t;
            return Some(Hit {
                t,
                label: CEILING,
                color: surface(
                    solid.ceiling_color,
                    1.0,
                    p.x,
                    p.z,
                    pixel_per_t * t,
                    salt ^ 0x77,
                ),
            });
        }
        if t_exit >= max_t {
            return None;
        }
        if next_c < next_r {
            col += step_c;
            t_enter = next_c;
            next_c += delta_c;
            entered_x = true;
        } else {
            row += step_r;
            t_enter = next_r;
            next_r += delta_r;
            entered_x = false;
        }
    }
}

/// Renders the view from the camera pose `pose` into `out`.
pub fn render(solid: &Solid, rig: &CameraRig, pose: &Pose, out: &mut View) {
    let cam = rig.intrinsics;
    let w = cam.width as usize;
    let rot: Rotation3<f64> = pose.rotation.to_rotation_matrix();
    let o = pose.position;
    out.rgb
        .par_chunks_mut(3 * w)
        .zip(out.depth.par_chunks_mut(w))
        .zip(out.labels.par_chunks_mut(w))
        .enumerate()
        .for_each(|(v, ((rgb, depth), labels))| {
            for u in 0..w {
                let ray = cam.ray(u as f64, v as f64);
                let d = rot * ray;
                let max_t = rig.max_range_m / ray.norm();
                match trace(solid, &o, &d, max_t, 1.0 / cam.fx) {
                    Some(hit) => {
                        depth[u] = hit.t as f32;
                        labels[u] = hit.label;
                        for k in 0..3 {
                            rgb[3 * u + k] = hit.color[k].clamp(0.0, 255.0) as u8;
                        }
                    }
                    None => {
                        depth[u] = 0.0;
                        labels[u] = navone_runtime::VOID;
                        rgb[3 * u..3 * u + 3].fill(0);
                    }
                }
            }
        });
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rig(pitch_deg: f64) -> CameraRig {
        CameraRig {
            intrinsics: Intrinsics::from_hfov(64, 48, 90.0),
            height_m: 1.25,
            pitch_deg,
            max_range_m: 10.0,
        }
    }

    #[test]
    fn the_optical_axis_looks_forward_and_down_by_the_pitch() {
        let pose = rig(20.0).pose(1.0, 2.0, 0.5);
        let axis = pose.rotation * Vector3::new(0.0, 0.0, 1.0);
        let forward = Pose::from_yaw(0.0, 0.0, 0.0, 0.5).forward();
        let horizontal = Vector3::new(axis.x, 0.0, axis.z).normalize();
        assert!((horizontal - forward).norm() < 1e-9);
        assert!((axis.y + 20f64.to_radians().sin()).abs() < 1e-9);
        // Image rows go down: optical +y points below the horizon.
        let down = pose.rotation * Vector3::new(0.0, 1.0, 0.0);
        assert!(down.y < -0.9);
    }
}
