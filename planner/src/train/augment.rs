//! Training augmentation (paper Appendix C.2): a random rotation in ±15° and translation up
//! to 15 % of the grid, applied to every map layer (nearest-neighbour for semantics and
//! occupancy, bilinear for RGB), to the path, goal and start targets and to the start pose;
//! and colour jitter (brightness, contrast, saturation ±30 %, hue ±10 %) on RGB. Cells
//! brought in from outside the map are void obstacles.

use crate::train::losses::start_target;
use navone_runtime::geometry::{wrap_angle, yaw_of_direction};
use navone_runtime::Pose;
use rand::Rng;

/// One sample on an `n`×`n` grid, row-major, channel-first for RGB.
#[derive(Debug, Clone)]
pub struct GridSample {
    pub n: usize,
    pub rgb: Vec<f32>,
    pub occ: Vec<f32>,
    pub sem: Vec<u32>,
    pub path: Vec<f32>,
    pub goal: Vec<f32>,
    /// Start as continuous (row, col) on the grid, and yaw.
    pub start: (f64, f64),
    pub yaw: f64,
}

/// A similarity of the grid: rotation `angle` (radians, positive turns the map so that a
/// robot's yaw grows, i.e. to the left) about the grid centre, then a shift `(dr, dc)` cells.
#[derive(Debug, Clone, Copy)]
pub struct Warp {
    pub angle: f64,
    pub dr: f64,
    pub dc: f64,
}

impl Warp {
    pub fn random(rng: &mut impl Rng, n: usize) -> Self {
        let t = 0.15 * n as f64;
        Self {
            angle: rng.random_range(-15f64..15.0).to_radians(),
            dr: rng.random_range(-t..t),
            dc: rng.random_range(-t..t),
        }
    }

    /// Maps a continuous (row, col) of the source to the warped grid. Directions `(dx, dz)`
    /// = `(dcol, drow)` turn by the same rotation, which is what makes positive angles turn
    /// yaw up: yaw_of_direction(R·d) = yaw_of_direction(d) + angle.
    pub fn forward(&self, n: usize, r: f64, c: f64) -> (f64, f64) {
        let h = n as f64 / 2.0;
        let (x, z) = (c - h, r - h);
        let (cs, sn) = (self.angle.cos(), self.angle.sin());
        // Rotation that adds `angle` to yaw = atan2(−dx, −dz): (dx, dz) ↦ (dx·cos + dz·sin,
        // −dx·sin + dz·cos).
        let (x2, z2) = (x * cs + z * sn, -x * sn + z * cs);
        (z2 + h + self.dr, x2 + h + self.dc)
    }

    /// The inverse of [`Warp::forward`].
    pub fn inverse(&self, n: usize, r: f64, c: f64) -> (f64, f64) {
        let h = n as f64 / 2.0;
        let (x2, z2) = (c - h - self.dc, r - h - self.dr);
        let (cs, sn) = (self.angle.cos(), self.angle.sin());
        let (x, z) = (x2 * cs - z2 * sn, x2 * sn + z2 * cs);
        (z + h, x + h)
    }
}

fn bilinear(v: &[f32], n: usize, r: f64, c: f64) -> f32 {
    let (fr, fc) = (r - 0.5, c - 0.5);
    let (r0, c0) = (fr.floor(), fc.floor());
    let (ar, ac) = ((fr - r0) as f32, (fc - c0) as f32);
    let at = |rr: f64, cc: f64| {
        if rr < 0.0 || cc < 0.0 || rr >= n as f64 || cc >= n as f64 {
            0.0
        } else {
            v[rr as usize * n + cc as usize]
        }
    };
    let top = at(r0, c0) * (1.0 - ac) + at(r0, c0 + 1.0) * ac;
    let bottom = at(r0 + 1.0, c0) * (1.0 - ac) + at(r0 + 1.0, c0 + 1.0) * ac;
    top * (1.0 - ar) + bottom * ar
}

impl GridSample {
    /// Applies a warp to every layer, the targets and the start pose.
    pub fn warped(&self, w: &Warp) -> GridSample {
        let n = self.n;
        let mut out = GridSample {
            n,
            rgb: vec![0.0; 3 * n * n],
            occ: vec![0.0; n * n],
            sem: vec![0; n * n],
            path: vec![0.0; n * n],
            goal: vec![0.0; n * n],
            start: w.forward(n, self.start.0, self.start.1),
            yaw: wrap_angle(self.yaw + w.angle),
        };
        for r in 0..n {
            for c in 0..n {
                let i = r * n + c;
                let (sr, sc) = w.inverse(n, r as f64 + 0.5, c as f64 + 0.5);
                let (nr, nc) = (sr.floor(), sc.floor());
                if nr >= 0.0 && nc >= 0.0 && nr < n as f64 && nc < n as f64 {
                    let j = nr as usize * n + nc as usize;
                    out.occ[i] = self.occ[j];
                    out.sem[i] = self.sem[j];
                }
                for k in 0..3 {
                    out.rgb[k * n * n + i] =
                        bilinear(&self.rgb[k * n * n..(k + 1) * n * n], n, sr, sc);
                }
                out.path[i] = bilinear(&self.path, n, sr, sc);
                out.goal[i] = bilinear(&self.goal, n, sr, sc);
            }
        }
        out
    }

    /// Colour jitter on RGB: brightness, contrast and saturation by factors in [0.7, 1.3],
    /// hue by up to ±0.1 of a turn (a rotation in the YIQ chroma plane).
    pub fn jitter_colour(&mut self, rng: &mut impl Rng) {
        let n2 = self.n * self.n;
        let b = rng.random_range(0.7f32..1.3);
        let contrast = rng.random_range(0.7f32..1.3);
        let sat = rng.random_range(0.7f32..1.3);
        let hue = rng.random_range(-0.1f32..0.1) * std::f32::consts::TAU;
        let mean = self.rgb.iter().sum::<f32>() / self.rgb.len().max(1) as f32 * b;
        let (hc, hs) = (hue.cos(), hue.sin());
        for i in 0..n2 {
            let (mut r, mut g, mut bl) = (
                self.rgb[i] * b,
                self.rgb[n2 + i] * b,
                self.rgb[2 * n2 + i] * b,
            );
            r = (r - mean) * contrast + mean;
            g = (g - mean) * contrast + mean;
            bl = (bl - mean) * contrast + mean;
            // YIQ: saturation scales and hue rotates the chroma (I, Q).
            let y = 0.299 * r + 0.587 * g + 0.114 * bl;
            let ci = 0.596 * r - 0.274 * g - 0.322 * bl;
            let cq = 0.211 * r - 0.523 * g + 0.312 * bl;
            let (i2, q2) = ((ci * hc - cq * hs) * sat, (ci * hs + cq * hc) * sat);
            self.rgb[i] = (y + 0.956 * i2 + 0.621 * q2).clamp(0.0, 1.0);
            self.rgb[n2 + i] = (y - 0.272 * i2 - 0.647 * q2).clamp(0.0, 1.0);
            self.rgb[2 * n2 + i] = (y - 1.106 * i2 + 1.703 * q2).clamp(0.0, 1.0);
        }
    }

    /// The start target and mask for the (possibly warped) start.
    pub fn start_target(&self) -> (Vec<f32>, Vec<f32>) {
        start_target(self.n, self.n, self.start.0, self.start.1)
    }

    /// Network pose features: normalised (col, row) and the yaw quaternion `[x, y, z, w]`.
    pub fn pose_features(&self) -> ([f32; 2], [f32; 4]) {
        let q = Pose::from_yaw(0.0, 0.0, 0.0, self.yaw).rotation_xyzw();
        (
            [
                (self.start.1 / self.n as f64) as f32,
                (self.start.0 / self.n as f64) as f32,
            ],
            [q[0] as f32, q[1] as f32, q[2] as f32, q[3] as f32],
        )
    }
}

/// The yaw of a direction in grid coordinates `(drow, dcol)`.
pub fn grid_yaw(dr: f64, dc: f64) -> f64 {
    yaw_of_direction(dc, dr)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// A room with a wall, a path along row 20 and a goal at its end.
    fn sample() -> GridSample {
        let n = 64;
        let mut s = GridSample {
            n,
            rgb: vec![0.5; 3 * n * n],
            occ: vec![0.0; n * n],
            sem: vec![0; n * n],
            path: vec![0.0; n * n],
            goal: vec![0.0; n * n],
            start: (20.5, 10.5),
            yaw: grid_yaw(0.0, 1.0), // facing along +col
        };
        for r in 8..56 {
            for c in 8..56 {
                s.occ[r * n + c] = 1.0;
                s.sem[r * n + c] = 2;
            }
        }
        for c in 10..50 {
            s.path[20 * n + c] = 1.0;
        }
        s.goal[20 * n + 49] = 1.0;
        s
    }

    #[test]
    fn warps_keep_targets_and_start_on_free_cells_and_the_pose_consistent() {
        let s = sample();
        let n = s.n;
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        for _ in 0..20 {
            let w = Warp::random(&mut rng, n);
            let a = s.warped(&w);
            let free = |r: f64, c: f64| {
                r >= 0.0
                    && c >= 0.0
                    && r < n as f64
                    && c < n as f64
                    && a.occ[r as usize * n + c as usize] > 0.5
            };
            assert!(
                free(a.start.0, a.start.1),
                "start {:?} under {w:?}",
                a.start
            );
            let g = a
                .goal
                .iter()
                .enumerate()
                .max_by(|x, y| x.1.total_cmp(y.1))
                .unwrap()
                .0;
            assert!(a.occ[g] > 0.5, "goal on an obstacle under {w:?}");
            for (i, &p) in a.path.iter().enumerate() {
                if p > 0.5 {
                    assert!(a.occ[i] > 0.5, "path cell {i} on an obstacle under {w:?}");
                }
            }
            // The robot still faces along its path: the path 10 cells ahead along the new yaw.
            let f = Pose::from_yaw(0.0, 0.0, 0.0, a.yaw).forward();
            let (ar, ac) = (a.start.0 + 10.0 * f.z, a.start.1 + 10.0 * f.x);
            let near = (-1i64..=1)
                .flat_map(|dr| (-1i64..=1).map(move |dc| (dr, dc)))
                .any(|(dr, dc)| {
                    let (r, c) = (ar as i64 + dr, ac as i64 + dc);
                    r >= 0
                        && c >= 0
                        && (r as usize) < n
                        && (c as usize) < n
                        && a.path[r as usize * n + c as usize] > 0.3
                });
            assert!(near, "path not ahead of the warped start under {w:?}");
            // Forward and inverse agree.
            let (r, c) = w.inverse(n, a.start.0, a.start.1);
            assert!((r - s.start.0).abs() < 1e-9 && (c - s.start.1).abs() < 1e-9);
        }
    }

    #[test]
    fn colour_jitter_stays_in_range_and_changes_colours() {
        let mut s = sample();
        for (i, v) in s.rgb.iter_mut().enumerate() {
            *v = (i % 97) as f32 / 97.0;
        }
        let before = s.rgb.clone();
        s.jitter_colour(&mut ChaCha8Rng::seed_from_u64(1));
        assert!(s.rgb.iter().all(|v| (0.0..=1.0).contains(v)));
        assert!(s.rgb.iter().zip(&before).any(|(a, b)| (a - b).abs() > 0.01));
    }
}
