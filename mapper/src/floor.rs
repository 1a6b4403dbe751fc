//! The floor plane: a RANSAC fit restricted to planes within `max_tilt_deg` of the input's
//! +Y, refined by least squares on its inliers, and the gravity alignment that moves it to
//! Y = 0. Ceilings are horizontal planes too: of the two best-supported horizontal planes,
//! the floor is the one below the cameras (or, with no cameras, the lower one).

use crate::config::FloorConfig;
use nalgebra::{Isometry3, Matrix3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use thiserror::Error;

#[derive(Debug, Error, PartialEq)]
pub enum FloorError {
    #[error("{0} points are too few to fit a floor (need at least 3)")]
    TooFewPoints(usize),
    #[error(
        "no plane within {max_tilt_deg}° of +Y has enough support among {points} points: \
         is the floor in view?"
    )]
    NoFloor { points: usize, max_tilt_deg: f64 },
}

/// A plane `n·p + d = 0` with unit normal `n` pointing up; `height(p) = n·p + d`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plane {
    pub normal: Vector3<f64>,
    pub d: f64,
}

impl Plane {
    pub fn height(&self, p: &Vector3<f64>) -> f64 {
        self.normal.dot(p) + self.d
    }

    /// Angle between the normal and +Y, degrees.
    pub fn tilt_deg(&self) -> f64 {
        self.normal.y.clamp(-1.0, 1.0).acos().to_degrees()
    }
}

/// The fitted floor and the transform that puts it at Y = 0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FloorFit {
    pub plane: Plane,
    pub inliers: usize,
    /// Rotates the normal onto +Y about the floor point below the points' centroid, then
    /// lifts that point to Y = 0, so X and Z move as little as possible.
    pub align: Isometry3<f64>,
}

fn plane_through(a: &Vector3<f64>, b: &Vector3<f64>, c: &Vector3<f64>) -> Option<Plane> {
    let n = (b - a).cross(&(c - a));
    let len = n.norm();
    if len < 1e-12 {
        return None;
    }
    let mut n = n / len;
    if n.y < 0.0 {
        n = -n;
    }
    Some(Plane {
        normal: n,
        d: -n.dot(a),
    })
}

/// Least-squares plane through `points` (smallest principal axis), oriented up.
fn refine(points: &[Vector3<f64>]) -> Option<Plane> {
    let n = points.len() as f64;
    let mean = points.iter().sum::<Vector3<f64>>() / n;
    let mut cov = Matrix3::zeros();
    for p in points {
        let d = p - mean;
        cov += d * d.transpose();
    }
    let eig = cov.symmetric_eigen();
    let (i, _) = eig
        .eigenvalues
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(b.1))?;
    let mut normal: Vector3<f64> = eig.eigenvectors.column(i).into();
    if normal.y < 0.0 {
        normal = -normal;
    }
    Some(Plane {
        normal,
        d: -normal.dot(&mean),
    })
}

/// The best-supported plane within the tilt limit among `points` that `keep` admits.
fn ransac(
    points: &[Vector3<f64>],
    keep: &[bool],
    cfg: &FloorConfig,
    rng: &mut impl Rng,
) -> Option<(Plane, usize)> {
    let idx: Vec<usize> = (0..points.len()).filter(|&i| keep[i]).collect();
    if idx.len() < 3 {
        return None;
    }
    let min_up = cfg.max_tilt_deg.to_radians().cos();
    let mut best: Option<(Plane, usize)> = None;
    for _ in 0..cfg.iterations {
        let pick = |rng: &mut _| &points[idx[Rng::random_range(rng, 0..idx.len())]];
        let (a, b, c) = (pick(rng), pick(rng), pick(rng));
        let Some(plane) = plane_through(a, b, c) else {
            continue;
        };
        if plane.normal.y < min_up {
            continue;
        }
        let support = idx
            .iter()
            .filter(|&&i| plane.height(&points[i]).abs() <= cfg.inlier_m)
            .count();
        if best.is_none_or(|(_, s)| support > s) {
            best = Some((plane, support));
        }
    }
    let (plane, _) = best?;
    let inliers: Vec<Vector3<f64>> = idx
        .iter()
        .map(|&i| points[i])
        .filter(|p| plane.height(p).abs() <= cfg.inlier_m)
        .collect();
    let refined = refine(&inliers)
        .filter(|r| r.normal.y >= min_up)
        .unwrap_or(plane);
    let support = idx
        .iter()
        .filter(|&&i| refined.height(&points[i]).abs() <= cfg.inlier_m)
        .count();
    Some((refined, support))
}

/// Fits the floor. `cameras` (camera centres, possibly empty) decide between floor and
/// ceiling: the floor has the cameras above it.
pub fn fit_floor(
    points: &[Vector3<f64>],
    cameras: Option<Vector3<f64>>,
    cfg: &FloorConfig,
) -> Result<FloorFit, FloorError> {
    if points.len() < 3 {
        return Err(FloorError::TooFewPoints(points.len()));
    }
    let no_floor = || FloorError::NoFloor {
        points: points.len(),
        max_tilt_deg: cfg.max_tilt_deg,
    };
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    let mut keep = vec![true; points.len()];
    let (first, first_support) = ransac(points, &keep, cfg, &mut rng).ok_or_else(no_floor)?;
    // A floor needs more than a handful of points.
    if first_support < 3.max(points.len() / 50) {
        return Err(no_floor());
    }
    for (k, p) in keep.iter_mut().zip(points) {
        *k = first.height(p).abs() > 3.0 * cfg.inlier_m;
    }
    let second = ransac(points, &keep, cfg, &mut rng)
        .filter(|&(_, s)| s * 10 >= first_support * 3)
        // Only a parallel plane is a ceiling candidate.
        .filter(|(p, _)| p.normal.angle(&first.normal).to_degrees() < 5.0);
    let centroid = points.iter().sum::<Vector3<f64>>() / points.len() as f64;
    let (plane, inliers) = match second {
        None => (first, first_support),
        Some(second) => {
            let below = |p: &Plane| match cameras {
                Some(c) => p.height(&c) > 0.0,
                None => true,
            };
            match (below(&first), below(&second.0)) {
                (true, false) => (first, first_support),
                (false, true) => second,
                // Both (or neither) below the cameras: the lower plane is the floor.
                _ if second.0.height(&centroid) > first.height(&centroid) => second,
                _ => (first, first_support),
            }
        }
    };
    let rotation = UnitQuaternion::rotation_between(&plane.normal, &Vector3::y())
        .unwrap_or_else(UnitQuaternion::identity);
    let foot = centroid - plane.normal * plane.height(&centroid);
    let lifted = Vector3::new(foot.x, 0.0, foot.z);
    // p' = R (p - foot) + lifted
    let align = Translation3::from(lifted) * rotation * Translation3::from(-foot);
    debug_assert!((align * Point3::from(foot)).y.abs() < 1e-9);
    Ok(FloorFit {
        plane,
        inliers,
        align,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tilted_floor(
        tilt_deg: f64,
        outliers: f64,
        with_ceiling: bool,
    ) -> (Vec<Vector3<f64>>, Vector3<f64>) {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let axis = Vector3::new(1.0, 0.0, 0.6).normalize();
        let tilt = UnitQuaternion::from_axis_angle(
            &nalgebra::Unit::new_normalize(axis),
            tilt_deg.to_radians(),
        );
        let n = 20_000;
        let mut pts = Vec::new();
        for i in 0..n {
            let out = (i as f64) < outliers * n as f64;
            let p = if out {
                Vector3::new(
                    rng.random_range(-5.0..5.0),
                    rng.random_range(-1.0..3.0),
                    rng.random_range(-5.0..5.0),
                )
            } else if with_ceiling && i % 2 == 0 {
                Vector3::new(
                    rng.random_range(-5.0..5.0),
                    2.6,
                    rng.random_range(-5.0..5.0),
                )
            } else {
                Vector3::new(
                    rng.random_range(-5.0..5.0),
                    rng.random_range(-0.004..0.004),
                    rng.random_range(-5.0..5.0),
                )
            };
            pts.push(tilt * p + Vector3::new(0.3, 0.8, -0.2));
        }
        (pts, tilt * Vector3::y())
    }

    #[test]
    fn a_floor_tilted_by_10_degrees_with_30_percent_outliers_is_recovered_within_1_degree() {
        let (pts, up) = tilted_floor(10.0, 0.3, false);
        let fit = fit_floor(&pts, None, &FloorConfig::default()).unwrap();
        let err = fit.plane.normal.angle(&up).to_degrees();
        assert!(err < 1.0, "normal off by {err}°");
        assert!((fit.plane.tilt_deg() - 10.0).abs() < 1.0);
        // After alignment the floor's points lie at Y = 0.
        let on_floor = pts[pts.len() - 1];
        let aligned = fit.align * Point3::from(on_floor);
        assert!(aligned.y.abs() < 0.01, "floor point at y = {}", aligned.y);
    }

    #[test]
    fn the_ceiling_is_not_taken_for_the_floor() {
        let (pts, _) = tilted_floor(0.0, 0.1, true);
        // Cameras at 1.25 m above the floor (which sits at y = 0.8 after the offset).
        let fit = fit_floor(
            &pts,
            Some(Vector3::new(0.3, 2.05, -0.2)),
            &FloorConfig::default(),
        )
        .unwrap();
        assert!((fit.plane.height(&Vector3::new(0.0, 0.8, 0.0))).abs() < 0.01);
        let without_cameras = fit_floor(&pts, None, &FloorConfig::default()).unwrap();
        assert!((without_cameras.plane.d - fit.plane.d).abs() < 0.01);
    }

    #[test]
    fn points_with_no_horizontal_plane_are_refused() {
        // A vertical wall only.
        let pts: Vec<Vector3<f64>> = (0..1000)
            .map(|i| Vector3::new((i % 40) as f64 * 0.05, (i / 40) as f64 * 0.05, 0.0))
            .collect();
        let err = fit_floor(&pts, None, &FloorConfig::default()).unwrap_err();
        assert!(matches!(err, FloorError::NoFloor { .. }), "{err}");
    }
}
