//! Clearance to the nearest obstacle anywhere on the map: an exact Euclidean distance
//! transform of the occupancy layer, computed once per map and looked up in world
//! coordinates during the control step.

use image::{GrayImage, Luma};
use navone_runtime::map::OCC_FREE;
use navone_runtime::{GridTransform, TopDownMap};

pub struct ObstacleField {
    width: usize,
    height: usize,
    transform: GridTransform,
    /// Distance in metres from each cell centre to the nearest obstacle cell's boundary.
    dist: Vec<f32>,
}

impl ObstacleField {
    pub fn new(map: &TopDownMap) -> Self {
        let (w, h) = (map.width(), map.height());
        // Cells outside the map are obstacles: pad by one ring.
        let obstacles = GrayImage::from_fn(w + 2, h + 2, |x, y| {
            let inside = x >= 1 && y >= 1 && x <= w && y <= h;
            Luma([
                if inside && map.occ.get_pixel(x - 1, y - 1).0[0] == OCC_FREE {
                    0
                } else {
                    255
                },
            ])
        });
        let sq = imageproc::distance_transform::euclidean_squared_distance_transform(&obstacles);
        let s = map.meta.meters_per_pixel;
        let mut dist = Vec::with_capacity((w * h) as usize);
        for y in 0..h {
            for x in 0..w {
                // Centre-to-centre distance less one cell: a lower bound of the distance
                // from anywhere near this centre (between it and its neighbours' centres,
                // where the lookup interpolates) to the obstacle cell's square. Less half a
                // diagonal would be exact at the centre; the other half covers interpolation.
                let d = (sq.get_pixel(x + 1, y + 1).0[0].sqrt() - 1.0) * s;
                dist.push(d.max(0.0) as f32);
            }
        }
        Self {
            width: w as usize,
            height: h as usize,
            transform: map.transform(),
            dist,
        }
    }

    /// The map's cell size, m.
    pub fn cell_size(&self) -> f64 {
        self.transform.meters_per_pixel
    }

    /// `p` moved up the clearance's slope until it has `need` metres of clearance, or has
    /// moved `max_push` metres, or the slope ends (the middle of a passage narrower than
    /// twice `need`); `p` itself where it already has `need`.
    pub fn push_clear(&self, p: [f64; 2], need: f64, max_push: f64) -> [f64; 2] {
        let h = self.cell_size();
        let step = h / 4.0;
        let (mut q, mut here) = (p, self.clearance(p[0], p[1]));
        let mut moved = 0.0;
        while here < need && moved + step <= max_push {
            let (gx, gz) = self.slope(q[0], q[1]);
            let g = gx.hypot(gz);
            if g < 1e-9 {
                break;
            }
            let next = [q[0] + step * gx / g, q[1] + step * gz / g];
            let there = self.clearance(next[0], next[1]);
            if there <= here {
                break;
            }
            (q, here, moved) = (next, there, moved + step);
        }
        q
    }

    /// Which way the clearance rises at a world point: its central differences one cell
    /// either side along x and z (not normalised).
    pub fn slope(&self, x: f64, z: f64) -> (f64, f64) {
        let h = self.cell_size();
        (
            self.clearance(x + h, z) - self.clearance(x - h, z),
            self.clearance(x, z + h) - self.clearance(x, z - h),
        )
    }

    /// Of the unit directions from `(x, z)`, the nearest to `towards` (unit) along which the
    /// clearance does not fall: `towards` itself where it does not run down the clearance's
    /// slope, else the slope's perpendicular on its side (along the obstacle's edge). `None`
    /// where the slope is flat or `towards` runs straight down it (no side to take).
    pub fn unclosing(&self, x: f64, z: f64, towards: [f64; 2]) -> Option<[f64; 2]> {
        let (gx, gz) = self.slope(x, z);
        let g = gx.hypot(gz);
        if g < 1e-9 {
            return None;
        }
        let (gx, gz) = (gx / g, gz / g);
        let down = towards[0] * gx + towards[1] * gz;
        if down >= 0.0 {
            return Some(towards);
        }
        let (ax, az) = (towards[0] - down * gx, towards[1] - down * gz);
        let a = ax.hypot(az);
        (a > 1e-6).then(|| [ax / a, az / a])
    }

    /// Clearance in metres at a world point, interpolated bilinearly between cell centres
    /// (0 outside the map).
    #[inline]
    pub fn clearance(&self, x: f64, z: f64) -> f64 {
        let (r, c) = self.transform.world_to_continuous(x, z);
        let (fr, fc) = (r - 0.5, c - 0.5);
        if fr < 0.0 || fc < 0.0 || fr >= (self.height - 1) as f64 || fc >= (self.width - 1) as f64 {
            return 0.0;
        }
        let (r0, c0) = (fr as usize, fc as usize);
        let (ar, ac) = (fr - r0 as f64, fc - c0 as f64);
        let at = |r: usize, c: usize| self.dist[r * self.width + c] as f64;
        let top = at(r0, c0) * (1.0 - ac) + at(r0, c0 + 1) * ac;
        let bottom = at(r0 + 1, c0) * (1.0 - ac) + at(r0 + 1, c0 + 1) * ac;
        top * (1.0 - ar) + bottom * ar
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::{Rgb, RgbImage};
    use navone_runtime::map::OCC_OBSTACLE;
    use navone_runtime::MapMeta;

    /// 3 m × 2 m of 5 cm cells, walls along z < 0.2 and z ≥ 1.8: a passage 1.6 m wide.
    fn passage() -> ObstacleField {
        let (w, h) = (60, 40);
        let occ = GrayImage::from_fn(w, h, |_, y| {
            Luma([if (4..36).contains(&y) {
                OCC_FREE
            } else {
                OCC_OBSTACLE
            }])
        });
        let rgb = RgbImage::from_pixel(w, h, Rgb([128, 128, 128]));
        let sem = GrayImage::new(w, h);
        let map = TopDownMap::new(MapMeta::at_origin(w, h, 0.05), rgb, sem, occ).unwrap();
        ObstacleField::new(&map)
    }

    #[test]
    fn a_point_too_near_a_wall_is_pushed_away_from_it_and_no_further_than_asked() {
        let f = passage();
        // Already clear: stays.
        assert_eq!(f.push_clear([1.5, 1.0], 0.3, 0.15), [1.5, 1.0]);
        // Near the lower wall, 0.3 m asked: pushed straight up, a step past it at most.
        let p = f.push_clear([1.5, 0.3], 0.3, 0.5);
        assert!((p[0] - 1.5).abs() < 0.01, "{p:?}");
        assert!(f.clearance(p[0], p[1]) >= 0.3, "{p:?}");
        let over = f.clearance(p[0], p[1]) - 0.3;
        assert!(
            over < 0.05 / 4.0 + 1e-6,
            "pushed on past the clearance asked: {p:?}"
        );
        // No further than max_push.
        let p = f.push_clear([1.5, 0.3], 0.3, 0.1);
        assert!((p[1] - 0.3).abs() <= 0.1 + 1e-9, "{p:?}");
        assert!(p[1] > 0.35, "{p:?}");
        // Asked for more than the passage has: stops near its middle, never through it.
        let p = f.push_clear([1.5, 0.3], 2.0, 3.0);
        assert!((p[1] - 1.0).abs() < 0.1, "{p:?}");
    }

    #[test]
    fn the_unclosing_direction_keeps_a_way_off_a_wall_and_slides_one_into_it_along_it() {
        let f = passage();
        let unit = |deg: f64| [deg.to_radians().cos(), deg.to_radians().sin()];
        let near = |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).abs() + (a[1] - b[1]).abs() < 1e-6;
        // Near the lower wall (z < 0.2): away from it or along it stays as asked.
        for deg in [0.0, 30.0, 90.0, 180.0] {
            let d = f.unclosing(1.5, 0.4, unit(deg)).unwrap();
            assert!(near(d, unit(deg)), "{deg}°: {d:?}");
        }
        // Into it: along it, on the side asked.
        let d = f.unclosing(1.5, 0.4, unit(-40.0)).unwrap();
        assert!(near(d, unit(0.0)), "{d:?}");
        let d = f.unclosing(1.5, 0.4, unit(-130.0)).unwrap();
        assert!(near(d, unit(180.0)), "{d:?}");
        // Straight into it: no side to take.
        assert_eq!(f.unclosing(1.5, 0.4, unit(-90.0)), None);
    }
}
