//! Plane-sweep stereo (Collins 1996): for each of `hypotheses` fronto-parallel planes of the
//! key frame, spaced uniformly in inverse depth, every neighbour is warped into the key
//! frame by the plane's homography and compared with a windowed zero-mean normalised
//! cross-correlation (ZNCC, insensitive to exposure and gain changes), computed with box
//! sums so a window costs O(1) per pixel. Costs are averaged over neighbours; the best
//! hypothesis is refined by a parabola through its neighbours' costs. A pixel keeps its depth
//! only when its window has texture, the best cost is low, it is distinct from the best cost
//! away from it, and the neighbours' own best hypotheses agree.

use super::{DepthEstimator, DepthView};
use crate::config::StereoConfig;
use nalgebra::{Matrix3, Vector3};
use rayon::prelude::*;

/// What one estimate did, for benchmarks.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SweepStats {
    /// Pixel × hypothesis × neighbour cost evaluations.
    pub evaluations: u64,
    /// Pixels given a depth.
    pub kept: usize,
}

pub struct PlaneSweep {
    pub cfg: StereoConfig,
    pub last: SweepStats,
}

impl PlaneSweep {
    pub fn new(cfg: StereoConfig) -> Self {
        Self {
            cfg,
            last: SweepStats::default(),
        }
    }
}

/// Box sums of `src` over a `(2r+1)²` window (clamped at the borders), row-parallel.
fn box_sum(src: &[f32], w: usize, h: usize, r: usize, tmp: &mut [f32], out: &mut [f32]) {
    // Horizontal running sums.
    tmp.par_chunks_mut(w)
        .zip(src.par_chunks(w))
        .for_each(|(t, s)| {
            let mut acc = 0.0f32;
            for &v in &s[..r.min(w)] {
                acc += v;
            }
            for x in 0..w {
                if x + r < w {
                    acc += s[x + r];
                }
                if x > r {
                    acc -= s[x - r - 1];
                }
                t[x] = acc;
            }
        });
    // Vertical running sums, a band of rows per task.
    out.par_chunks_mut(w).enumerate().for_each(|(y, o)| {
        let lo = y.saturating_sub(r);
        let hi = (y + r).min(h - 1);
        o.fill(0.0);
        for yy in lo..=hi {
            for (v, t) in o.iter_mut().zip(&tmp[yy * w..(yy + 1) * w]) {
                *v += *t;
            }
        }
    });
}

/// Bilinear sample, `None` outside the image.
#[inline]
fn sample(img: &[f32], w: usize, h: usize, x: f32, y: f32) -> Option<f32> {
    if !(x >= 0.0 && y >= 0.0 && x <= (w - 1) as f32 && y <= (h - 1) as f32) {
        return None;
    }
    let (x0, y0) = (x as usize, y as usize);
    let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
    let (fx, fy) = (x - x0 as f32, y - y0 as f32);
    let a = img[y0 * w + x0] * (1.0 - fx) + img[y0 * w + x1] * fx;
    let b = img[y1 * w + x0] * (1.0 - fx) + img[y1 * w + x1] * fx;
    Some(a * (1.0 - fy) + b * fy)
}

/// Inverse depth of hypothesis `k` of `cfg.hypotheses`, uniform from `1 / max_depth` to
/// `1 / min_depth`.
fn plane_inv_depth(cfg: &StereoConfig, k: usize) -> f64 {
    let (a, b) = (1.0 / cfg.max_depth_m, 1.0 / cfg.min_depth_m);
    a + (b - a) * k as f64 / (cfg.hypotheses - 1) as f64
}

/// The cost volume of one estimate: per hypothesis and pixel the summed cost over the
/// neighbours and how many saw it, each neighbour's own best hypothesis, the key frame's
/// window statistics, and scratch buffers (all `w × h`).
struct Volume {
    w: usize,
    h: usize,
    /// Window radius and area, pixels.
    r: usize,
    area: f32,
    s_i: Vec<f32>,
    s_ii: Vec<f32>,
    volume: Vec<f32>,
    counts: Vec<u8>,
    own_best: Vec<Vec<(f32, u16)>>,
    tmp: Vec<f32>,
    warped: Vec<f32>,
    valid: Vec<f32>,
    /// Box sums of the warped image, its square, its product with the key, and validity.
    s_w: Vec<f32>,
    s_ww: Vec<f32>,
    s_iw: Vec<f32>,
    s_v: Vec<f32>,
    ww: Vec<f32>,
    iw: Vec<f32>,
}

impl Volume {
    fn new(cfg: &StereoConfig, key: &DepthView, neighbours: usize) -> Self {
        let (w, h) = (key.camera.width as usize, key.camera.height as usize);
        let (n, d, r) = (w * h, cfg.hypotheses, cfg.window_radius);
        let zeros = || vec![0f32; n];
        let mut v = Self {
            w,
            h,
            r,
            area: ((2 * r + 1) * (2 * r + 1)) as f32,
            s_i: zeros(),
            s_ii: zeros(),
            volume: vec![f32::INFINITY; d * n],
            counts: vec![0u8; d * n],
            own_best: vec![vec![(f32::INFINITY, 0); n]; neighbours],
            tmp: zeros(),
            warped: zeros(),
            valid: zeros(),
            s_w: zeros(),
            s_ww: zeros(),
            s_iw: zeros(),
            s_v: zeros(),
            ww: zeros(),
            iw: zeros(),
        };
        box_sum(key.gray, w, h, r, &mut v.tmp, &mut v.s_i);
        let sq: Vec<f32> = key.gray.iter().map(|v| v * v).collect();
        box_sum(&sq, w, h, r, &mut v.tmp, &mut v.s_ii);
        v
    }

    /// Warps neighbour `nb` into the key frame by the homography of the plane at inverse
    /// depth `q`: `p = A·(x, y, 1) + b·q` in the neighbour's pixels.
    fn warp(&mut self, nb: &DepthView, a32: &Matrix3<f32>, b32: &Vector3<f32>, q: f32) {
        let w = self.w;
        let a32 = glam::Mat3A::from_cols_slice(a32.as_slice());
        let b32 = glam::Vec3A::new(b32.x, b32.y, b32.z);
        let (nw, nh) = (nb.camera.width as usize, nb.camera.height as usize);
        self.warped
            .par_chunks_mut(w)
            .zip(self.valid.par_chunks_mut(w))
            .enumerate()
            .for_each(|(y, (wr, vr))| {
                for x in 0..w {
                    let p = a32 * glam::Vec3A::new(x as f32, y as f32, 1.0) + b32 * q;
                    let s = if p.z > 1e-6 {
                        sample(nb.gray, nw, nh, p.x / p.z, p.y / p.z)
                    } else {
                        None
                    };
                    wr[x] = s.unwrap_or(0.0);
                    vr[x] = s.is_some() as u8 as f32;
                }
            });
    }

    /// Adds the ZNCC cost of the warped neighbour `j` under hypothesis `k` to the volume,
    /// where the whole window landed inside the neighbour and both windows have texture.
    fn score(&mut self, key: &DepthView, cfg: &StereoConfig, j: usize, k: usize) {
        let (w, h, r, area) = (self.w, self.h, self.r, self.area);
        let n = w * h;
        self.ww
            .par_iter_mut()
            .zip(self.iw.par_iter_mut())
            .zip(self.warped.par_iter().zip(key.gray.par_iter()))
            .for_each(|((a, b), (&wv, &iv))| {
                *a = wv * wv;
                *b = wv * iv;
            });
        box_sum(&self.warped, w, h, r, &mut self.tmp, &mut self.s_w);
        box_sum(&self.ww, w, h, r, &mut self.tmp, &mut self.s_ww);
        box_sum(&self.iw, w, h, r, &mut self.tmp, &mut self.s_iw);
        box_sum(&self.valid, w, h, r, &mut self.tmp, &mut self.s_v);
        let vol = &mut self.volume[k * n..(k + 1) * n];
        let cnt = &mut self.counts[k * n..(k + 1) * n];
        let best = &mut self.own_best[j];
        let min_var = cfg.min_texture * cfg.min_texture;
        let (s_i, s_ii, s_w, s_ww, s_iw, s_v) = (
            &self.s_i, &self.s_ii, &self.s_w, &self.s_ww, &self.s_iw, &self.s_v,
        );
        vol.par_iter_mut()
            .zip(cnt.par_iter_mut())
            .zip(best.par_iter_mut())
            .enumerate()
            .for_each(|(i, ((v, c), b))| {
                // The whole window must land inside the neighbour.
                if s_v[i] < area - 0.5 {
                    return;
                }
                let (mi, mw) = (s_i[i] / area, s_w[i] / area);
                let vi = s_ii[i] / area - mi * mi;
                let vw = s_ww[i] / area - mw * mw;
                if vi < min_var || vw < min_var {
                    return;
                }
                let zncc = (s_iw[i] / area - mi * mw) / (vi * vw).sqrt();
                let cost = 1.0 - zncc.clamp(-1.0, 1.0);
                *v = if *c == 0 { cost } else { *v + cost };
                *c += 1;
                if cost < b.0 {
                    *b = (cost, k as u16);
                }
            });
    }

    /// The depth of pixel `i`: the best mean cost over all neighbours, kept when the window
    /// has texture, the cost is low and distinct from the best away from it, and the
    /// neighbours' own minima agree; refined by a parabola through the neighbours' costs.
    fn depth(&self, cfg: &StereoConfig, m: u8, i: usize) -> Option<f32> {
        let (n, d, area) = (self.w * self.h, cfg.hypotheses, self.area);
        let min_var = cfg.min_texture * cfg.min_texture;
        let vi = self.s_ii[i] / area - (self.s_i[i] / area).powi(2);
        if vi < min_var {
            return None;
        }
        // Mean over neighbours; a hypothesis must be seen by all of them.
        let cost = |k: usize| {
            if self.counts[k * n + i] == m {
                self.volume[k * n + i] / m as f32
            } else {
                f32::INFINITY
            }
        };
        let (kb, cb) = (0..d)
            .map(|k| (k, cost(k)))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .expect("at least one hypothesis");
        if cb.is_nan() || cb > cfg.max_cost || kb == 0 || kb + 1 == d {
            return None;
        }
        let second = (0..d)
            .filter(|&k| k + 2 < kb || k > kb + 2)
            .map(cost)
            .fold(f32::INFINITY, f32::min);
        if cb > cfg.distinctness * second {
            return None;
        }
        // The neighbours' own minima agree with the joint one.
        let agree = self
            .own_best
            .iter()
            .all(|b| (b[i].1 as i64 - kb as i64).abs() <= cfg.agreement as i64);
        if !agree {
            return None;
        }
        let (c0, c2) = (cost(kb - 1), cost(kb + 1));
        let denom = c0 - 2.0 * cb + c2;
        let shift = if denom.is_finite() && denom > 1e-9 {
            (0.5 * (c0 - c2) / denom).clamp(-0.5, 0.5)
        } else {
            0.0
        };
        let (a, b) = (
            plane_inv_depth(cfg, kb) as f32,
            plane_inv_depth(cfg, kb + 1) as f32,
        );
        Some(1.0 / (a + (b - a) * shift))
    }
}

/// The homography parts mapping key pixels into neighbour `nb`'s: `A = K·R_nk·K⁻¹` and
/// `b = K·t_nk`, so a key pixel on the plane at inverse depth `q` lands at `A·x + b·q`.
fn homography(key: &DepthView, nb: &DepthView) -> (Matrix3<f32>, Vector3<f32>) {
    let cam = key.camera;
    let k_mat = Matrix3::new(cam.fx, 0.0, cam.cx, 0.0, cam.fy, cam.cy, 0.0, 0.0, 1.0);
    let k_inv = k_mat.try_inverse().expect("positive focal lengths");
    let r_wk = key.pose.rotation.to_rotation_matrix();
    let r_wn = nb.pose.rotation.to_rotation_matrix();
    let r_nk = r_wn.inverse() * r_wk;
    let t_nk = r_wn.inverse() * (key.pose.position - nb.pose.position);
    let a_mat = k_mat * r_nk.matrix() * k_inv;
    let b: Vector3<f64> = k_mat * t_nk;
    (a_mat.cast::<f32>(), b.cast::<f32>())
}

impl DepthEstimator for PlaneSweep {
    fn estimate(&mut self, key: &DepthView, neighbours: &[DepthView], out: &mut [f32]) {
        out.fill(0.0);
        self.last = SweepStats::default();
        if neighbours.is_empty() {
            return;
        }
        let cfg = &self.cfg;
        let mut v = Volume::new(cfg, key, neighbours.len());
        let mut evaluations = 0u64;
        for (j, nb) in neighbours.iter().enumerate() {
            let (a32, b32) = homography(key, nb);
            for k in 0..cfg.hypotheses {
                v.warp(nb, &a32, &b32, plane_inv_depth(cfg, k) as f32);
                v.score(key, cfg, j, k);
                evaluations += (v.w * v.h) as u64;
            }
        }
        let m = neighbours.len() as u8;
        let kept: usize = out
            .par_iter_mut()
            .enumerate()
            .map(|(i, o)| match v.depth(cfg, m, i) {
                Some(d) => {
                    *o = d;
                    1
                }
                None => 0,
            })
            .sum();
        self.last = SweepStats { evaluations, kept };
    }

    fn last_evaluations(&self) -> u64 {
        self.last.evaluations
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;
    use navone_rgbd::Intrinsics;
    use navone_runtime::Pose;

    fn hash(a: i64, b: i64) -> f32 {
        let mut h = (a as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
            ^ (b as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F);
        h ^= h >> 29;
        h = h.wrapping_mul(0xBF58_476D_1CE4_E5B9);
        h ^= h >> 32;
        (h >> 40) as f32 / (1u64 << 24) as f32
    }

    /// Grey level of the plane's texture at world (x, y): bilinear value noise, 2 cm cells.
    fn texture(x: f64, y: f64, textured: bool) -> f32 {
        if !textured {
            return 128.0;
        }
        let (u, v) = (x / 0.02, y / 0.02);
        let (i, j) = (u.floor(), v.floor());
        let (fx, fy) = ((u - i) as f32, (v - j) as f32);
        let (i, j) = (i as i64, j as i64);
        let a = hash(i, j) * (1.0 - fx) + hash(i + 1, j) * fx;
        let b = hash(i, j + 1) * (1.0 - fx) + hash(i + 1, j + 1) * fx;
        60.0 + 140.0 * (a * (1.0 - fy) + b * fy)
    }

    /// A camera at `x` looking along +Z at a plane Z = `z`; the left half of the plane
    /// (world x < 0) is textured, the right half one flat grey when `flat_right`.
    fn view(cam: &Intrinsics, x: f64, z: f64, flat_right: bool) -> (Pose, Vec<f32>) {
        view_from(cam, Vector3::new(x, 0.0, 0.0), z, flat_right)
    }

    /// The camera at `c` (optical axes = world axes) looking at the plane Z = `z`.
    fn view_from(cam: &Intrinsics, c: Vector3<f64>, z: f64, flat_right: bool) -> (Pose, Vec<f32>) {
        let pose = Pose {
            position: c,
            rotation: UnitQuaternion::identity(),
        };
        let mut img = Vec::new();
        for v in 0..cam.height {
            for u in 0..cam.width {
                let r = cam.ray(u as f64, v as f64);
                let dz = z - c.z;
                let (wx, wy) = (c.x + r.x * dz, c.y + r.y * dz);
                img.push(texture(wx, wy, !(flat_right && wx > 0.0)));
            }
        }
        (pose, img)
    }

    fn run(flat_right: bool) -> (Intrinsics, Vec<f32>) {
        let cam = Intrinsics::from_hfov(160, 120, 60.0);
        let z = 2.0;
        let (kp, ki) = view(&cam, 0.0, z, flat_right);
        let (ap, ai) = view(&cam, 0.15, z, flat_right);
        let (bp, bi) = view(&cam, -0.15, z, flat_right);
        let mut sweep = PlaneSweep::new(StereoConfig::default());
        let key = DepthView {
            camera: &cam,
            pose: &kp,
            gray: &ki,
        };
        let nbs = [
            DepthView {
                camera: &cam,
                pose: &ap,
                gray: &ai,
            },
            DepthView {
                camera: &cam,
                pose: &bp,
                gray: &bi,
            },
        ];
        let mut out = vec![0.0; ki.len()];
        sweep.estimate(&key, &nbs, &mut out);
        assert_eq!(sweep.last.evaluations, 2 * 64 * ki.len() as u64);
        (cam, out)
    }

    #[test]
    fn a_textured_plane_is_recovered_within_2_percent() {
        let (_, out) = run(false);
        let mut kept: Vec<f32> = out.iter().copied().filter(|&d| d > 0.0).collect();
        assert!(
            kept.len() > out.len() / 2,
            "only {} of {} pixels kept",
            kept.len(),
            out.len()
        );
        kept.sort_by(f32::total_cmp);
        let median = kept[kept.len() / 2];
        assert!((median - 2.0).abs() < 0.04, "median depth {median}");
        let within = kept.iter().filter(|&&d| (d - 2.0).abs() < 0.04).count();
        assert!(
            within as f64 > 0.95 * kept.len() as f64,
            "{within} of {} within 2 %",
            kept.len()
        );
    }

    /// The robot's camera convention (optical z along world −Z, y down) moving forward.
    #[test]
    fn forward_motion_with_the_robot_camera_convention() {
        sweep_robot_camera(Vector3::new(0.0, 1.25, -0.3), 0.0);
    }

    #[test]
    fn a_turned_neighbour_beside_the_key_frame() {
        sweep_robot_camera(Vector3::new(0.3, 1.25, 0.0), 20.0);
    }

    fn sweep_robot_camera(nb: Vector3<f64>, nb_yaw_deg: f64) {
        let cam = Intrinsics::from_hfov(160, 120, 90.0);
        let optical = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
        let shoot = |c: Vector3<f64>, yaw: f64| {
            let rot =
                UnitQuaternion::from_axis_angle(&Vector3::y_axis(), yaw.to_radians()) * optical;
            let pose = Pose {
                position: c,
                rotation: rot,
            };
            let mut img = Vec::new();
            for v in 0..cam.height {
                for u in 0..cam.width {
                    let d = rot * cam.ray(u as f64, v as f64);
                    let t = (-2.0 - c.z) / d.z;
                    let p = c + d * t;
                    img.push(texture(p.x, p.y, true));
                }
            }
            (pose, img)
        };
        let (kp, ki) = shoot(Vector3::new(0.0, 1.25, 0.0), 0.0);
        let (np, ni) = shoot(nb, nb_yaw_deg);
        let mut sweep = PlaneSweep::new(StereoConfig::default());
        let mut out = vec![0.0; ki.len()];
        sweep.estimate(
            &DepthView {
                camera: &cam,
                pose: &kp,
                gray: &ki,
            },
            &[DepthView {
                camera: &cam,
                pose: &np,
                gray: &ni,
            }],
            &mut out,
        );
        let mut kept: Vec<f32> = out.iter().copied().filter(|&d| d > 0.0).collect();
        kept.sort_by(f32::total_cmp);
        assert!(kept.len() > 1000, "{} kept", kept.len());
        let median = kept[kept.len() / 2];
        assert!(
            (median - 2.0).abs() < 0.04,
            "median depth {median}, p10 {}, p90 {}",
            kept[kept.len() / 10],
            kept[kept.len() * 9 / 10]
        );
    }

    #[test]
    fn a_textureless_patch_is_left_empty() {
        let (cam, out) = run(true);
        let w = cam.width as usize;
        // Columns well inside the flat half (world x > 0 at every depth the sweep tries near
        // the plane) get no depth at all.
        let flat: Vec<f32> = (0..out.len())
            .filter(|i| i % w > w / 2 + 12)
            .map(|i| out[i])
            .collect();
        assert!(
            flat.iter().all(|&d| d == 0.0),
            "{} flat pixels got a depth",
            flat.iter().filter(|&&d| d > 0.0).count()
        );
        let textured = (0..out.len())
            .filter(|i| i % w < w / 2 - 12 && out[*i] > 0.0)
            .count();
        assert!(textured > 1000, "{textured} textured pixels kept");
    }
}
