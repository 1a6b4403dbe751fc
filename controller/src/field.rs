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

    /// Clearance in metres at a world point, interpolated bilinearly between cell centres
    /// (0 outside the map).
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
