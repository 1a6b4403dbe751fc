//! The top-down map: aligned RGB, semantic (MP3D-41 ids) and occupancy (free, obstacle,
//! unknown: `occupancy`) layers plus the metadata that ties pixels to the world; validation
//! and resampling to a model grid.

use crate::categories::{FLOOR, NUM_CATEGORIES};
use crate::geometry::{GridTransform, Pixel};
use image::{GrayImage, Luma, Rgb, RgbImage};
use serde::{Deserialize, Serialize};
use thiserror::Error;

pub use crate::occupancy::{Occupancy, OCC_FREE, OCC_OBSTACLE, OCC_UNKNOWN};

/// `map.ron`: what ties the layers to the world.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MapMeta {
    /// Cell size `s` in metres.
    pub meters_per_pixel: f64,
    /// World X of the left edge of column 0.
    pub origin_x: f64,
    /// World Z of the top edge of row 0.
    pub origin_z: f64,
    pub width: u32,
    pub height: u32,
    /// World Y of the floor the map was cut at (0 for gravity-aligned maps).
    #[serde(default)]
    pub floor_y: f64,
}

impl MapMeta {
    /// A grid of `width × height` cells of `meters_per_pixel` whose corner is the world
    /// origin, on a floor at Y = 0 (hand-made maps, benches).
    pub fn at_origin(width: u32, height: u32, meters_per_pixel: f64) -> Self {
        Self {
            meters_per_pixel,
            origin_x: 0.0,
            origin_z: 0.0,
            width,
            height,
            floor_y: 0.0,
        }
    }

    pub fn transform(&self) -> GridTransform {
        GridTransform::new(self.origin_x, self.origin_z, self.meters_per_pixel)
    }
}

/// What is wrong with a map.
#[derive(Debug, Error, PartialEq)]
pub enum MapError {
    #[error("meters_per_pixel is {0}; expected a finite value > 0")]
    BadScale(f64),
    #[error("origin ({0}, {1}) is not finite")]
    BadOrigin(f64, f64),
    #[error("map is {0}×{1}; expected width and height ≥ 1")]
    Empty(u32, u32),
    #[error("{layer} layer is {found_w}×{found_h} but map.ron says {width}×{height}")]
    SizeMismatch {
        layer: &'static str,
        width: u32,
        height: u32,
        found_w: u32,
        found_h: u32,
    },
    #[error("semantic class {value} at row {row}, column {col}; expected an MP3D-41 id 0..=40")]
    ClassOutOfRange { row: u32, col: u32, value: u8 },
    #[error(
        "occupancy value {value} at row {row}, column {col}; expected 0 (obstacle), 205 \
         (unknown) or 255 (free)"
    )]
    OccupancyValue { row: u32, col: u32, value: u8 },
    #[error("resampling to {0}×{0} asked for; expected a grid size ≥ 1")]
    BadGrid(u32),
    #[error(
        "crop to {rect} asked for; expected a non-empty rectangle inside the {width}×{height} map"
    )]
    BadCrop {
        rect: String,
        width: u32,
        height: u32,
    },
}

/// Aligned RGB / semantic / occupancy layers of one floor.
#[derive(Debug, Clone, PartialEq)]
pub struct TopDownMap {
    pub meta: MapMeta,
    pub rgb: RgbImage,
    /// MP3D-41 class id per cell.
    pub sem: GrayImage,
    /// 255 free, 0 obstacle, 205 unknown (`occupancy`).
    pub occ: GrayImage,
}

impl TopDownMap {
    /// Builds a map and validates it.
    pub fn new(
        meta: MapMeta,
        rgb: RgbImage,
        sem: GrayImage,
        occ: GrayImage,
    ) -> Result<Self, MapError> {
        let map = Self {
            meta,
            rgb,
            sem,
            occ,
        };
        map.validate()?;
        Ok(map)
    }

    /// Checks every invariant that the rest of the system relies on.
    pub fn validate(&self) -> Result<(), MapError> {
        let m = &self.meta;
        if !m.meters_per_pixel.is_finite() || m.meters_per_pixel <= 0.0 {
            return Err(MapError::BadScale(m.meters_per_pixel));
        }
        if !m.origin_x.is_finite() || !m.origin_z.is_finite() || !m.floor_y.is_finite() {
            return Err(MapError::BadOrigin(m.origin_x, m.origin_z));
        }
        if m.width == 0 || m.height == 0 {
            return Err(MapError::Empty(m.width, m.height));
        }
        for (layer, (w, h)) in [
            ("rgb", self.rgb.dimensions()),
            ("sem", self.sem.dimensions()),
            ("occ", self.occ.dimensions()),
        ] {
            if (w, h) != (m.width, m.height) {
                return Err(MapError::SizeMismatch {
                    layer,
                    width: m.width,
                    height: m.height,
                    found_w: w,
                    found_h: h,
                });
            }
        }
        if let Some((col, row, p)) = self
            .sem
            .enumerate_pixels()
            .find(|(_, _, p)| p.0[0] as usize >= NUM_CATEGORIES)
        {
            return Err(MapError::ClassOutOfRange {
                row,
                col,
                value: p.0[0],
            });
        }
        if let Some((col, row, p)) = self
            .occ
            .enumerate_pixels()
            .find(|(_, _, p)| Occupancy::from_value(p.0[0]).is_none())
        {
            return Err(MapError::OccupancyValue {
                row,
                col,
                value: p.0[0],
            });
        }
        Ok(())
    }

    /// Derives the occupancy layer from the semantic one (free iff floor, paper A.1 Step 5).
    pub fn occupancy_from_semantics(sem: &GrayImage) -> GrayImage {
        GrayImage::from_fn(sem.width(), sem.height(), |x, y| {
            Luma([if sem.get_pixel(x, y).0[0] == FLOOR {
                OCC_FREE
            } else {
                OCC_OBSTACLE
            }])
        })
    }

    pub fn width(&self) -> u32 {
        self.meta.width
    }

    pub fn height(&self) -> u32 {
        self.meta.height
    }

    pub fn transform(&self) -> GridTransform {
        self.meta.transform()
    }

    /// Whether the pixel lies inside the map.
    pub fn contains(&self, p: Pixel) -> bool {
        p.row >= 0
            && p.col >= 0
            && p.row < self.meta.height as i64
            && p.col < self.meta.width as i64
    }

    /// Whether the pixel is inside the map and free.
    pub fn is_free(&self, p: Pixel) -> bool {
        self.contains(p) && self.occ.get_pixel(p.col as u32, p.row as u32).0[0] == OCC_FREE
    }

    /// The occupancy of a pixel, `None` outside the map.
    pub fn occupancy_at(&self, p: Pixel) -> Option<Occupancy> {
        self.contains(p).then(|| {
            let v = self.occ.get_pixel(p.col as u32, p.row as u32).0[0];
            Occupancy::from_value(v).unwrap_or(Occupancy::Obstacle)
        })
    }

    /// Whether the pixel is inside the map and something has observed it.
    pub fn is_observed(&self, p: Pixel) -> bool {
        self.occupancy_at(p)
            .is_some_and(|o| o != Occupancy::Unknown)
    }

    /// Semantic class at a pixel, `None` outside the map.
    pub fn class_at(&self, p: Pixel) -> Option<u8> {
        self.contains(p)
            .then(|| self.sem.get_pixel(p.col as u32, p.row as u32).0[0])
    }

    /// Resamples onto a `size`×`size` model grid with one uniform cell size. The map is first
    /// padded at the bottom and right to a square (void, obstacle, black), so the origin stays
    /// where it was and the new cell size is `side·s/size`: the pixel↔world transform of the
    /// result is exact. RGB is bilinear (sampled at cell centres), semantics nearest-neighbour.
    /// Occupancy is conservative: a cell is free only if every source cell it overlaps is
    /// free, so that thin walls survive downsampling (nearest-neighbour would drop most of a
    /// 0.1 m wall on a 0.2 m grid and let paths through it); it is an obstacle if any of them
    /// is (or it reaches past the map), and unknown otherwise.
    pub fn resample_square(&self, size: u32) -> Result<TopDownMap, MapError> {
        if size == 0 {
            return Err(MapError::BadGrid(size));
        }
        let side = self.meta.width.max(self.meta.height);
        let scale = side as f64 / size as f64;
        let (w, h) = (self.meta.width as i64, self.meta.height as i64);
        // Source continuous coordinate of the centre of target cell i.
        let src = |i: u32| (i as f64 + 0.5) * scale;
        let nearest = |img: &GrayImage, fill: u8, x: u32, y: u32| {
            let (sx, sy) = (src(x).floor() as i64, src(y).floor() as i64);
            if sx < w && sy < h {
                *img.get_pixel(sx as u32, sy as u32)
            } else {
                Luma([fill])
            }
        };
        let sem = GrayImage::from_fn(size, size, |x, y| nearest(&self.sem, 0, x, y));
        let span = |i: u32, n: i64| {
            let lo = (i as f64 * scale).floor() as i64;
            let hi = (((i + 1) as f64 * scale).ceil() as i64).max(lo + 1);
            (lo, hi, hi <= n)
        };
        let occ = GrayImage::from_fn(size, size, |x, y| {
            let (c0, c1, inside_c) = span(x, w);
            let (r0, r1, inside_r) = span(y, h);
            if !(inside_c && inside_r) {
                return Luma([OCC_OBSTACLE]);
            }
            let mut cell = OCC_FREE;
            for r in r0..r1 {
                for c in c0..c1 {
                    match self.occ.get_pixel(c as u32, r as u32).0[0] {
                        OCC_OBSTACLE => return Luma([OCC_OBSTACLE]),
                        OCC_UNKNOWN => cell = OCC_UNKNOWN,
                        _ => {}
                    }
                }
            }
            Luma([cell])
        });
        let rgb_at = |x: i64, y: i64| -> [f64; 3] {
            if x < w && y < h {
                let p = self
                    .rgb
                    .get_pixel(x.clamp(0, w - 1) as u32, y.clamp(0, h - 1) as u32);
                [p.0[0] as f64, p.0[1] as f64, p.0[2] as f64]
            } else {
                [0.0; 3]
            }
        };
        let rgb = RgbImage::from_fn(size, size, |x, y| {
            // Bilinear between source cell centres (clamped at the map's own border).
            let fx = (src(x) - 0.5).max(0.0);
            let fy = (src(y) - 0.5).max(0.0);
            let (x0, y0) = (fx.floor() as i64, fy.floor() as i64);
            let (ax, ay) = (fx - x0 as f64, fy - y0 as f64);
            let (x1, y1) = ((x0 + 1).min(w - 1).max(x0), (y0 + 1).min(h - 1).max(y0));
            let (p00, p01, p10, p11) = (
                rgb_at(x0, y0),
                rgb_at(x1, y0),
                rgb_at(x0, y1),
                rgb_at(x1, y1),
            );
            let mut out = [0u8; 3];
            for k in 0..3 {
                let top = p00[k] * (1.0 - ax) + p01[k] * ax;
                let bottom = p10[k] * (1.0 - ax) + p11[k] * ax;
                out[k] = (top * (1.0 - ay) + bottom * ay).round().clamp(0.0, 255.0) as u8;
            }
            Rgb(out)
        });
        let meta = MapMeta {
            meters_per_pixel: self.meta.meters_per_pixel * scale,
            width: size,
            height: size,
            ..self.meta
        };
        TopDownMap::new(meta, rgb, sem, occ)
    }
}

/// Per cell (row-major), whether its centre lies at least `radius_cells` from every cell
/// seen to be an obstacle: where a round robot's centre may be. Unknown cells are no
/// obstacle here (an explorer plans through them).
pub fn footprint_fits(map: &TopDownMap, radius_cells: f64) -> Vec<bool> {
    let r2 = radius_cells * radius_cells;
    squared_clearance(map, |v| v == OCC_OBSTACLE)
        .map(|d2| d2 >= r2)
        .collect()
}

/// Per cell (row-major), the distance in cells from its centre to the centre of the nearest
/// cell whose occupancy value is `blocking` (unbounded when there is none).
pub fn clearance_cells(map: &TopDownMap, blocking: impl Fn(u8) -> bool) -> Vec<f32> {
    squared_clearance(map, blocking)
        .map(|d2| d2.sqrt() as f32)
        .collect()
}

fn squared_clearance(map: &TopDownMap, blocking: impl Fn(u8) -> bool) -> impl Iterator<Item = f64> {
    let cells = GrayImage::from_fn(map.width(), map.height(), |x, y| {
        Luma([if blocking(map.occ.get_pixel(x, y).0[0]) {
            255
        } else {
            0
        }])
    });
    imageproc::distance_transform::euclidean_squared_distance_transform(&cells)
        .into_raw()
        .into_iter()
}

/// Whether a circular footprint at `(x, z)` overlaps an obstacle cell (or leaves the map).
pub fn footprint_collides(map: &TopDownMap, x: f64, z: f64, radius: f64) -> bool {
    let t = map.transform();
    let s = t.meters_per_pixel;
    let lo = t.world_to_pixel(x - radius, z - radius);
    let hi = t.world_to_pixel(x + radius, z + radius);
    for r in lo.row..=hi.row {
        for c in lo.col..=hi.col {
            let p = Pixel::new(r, c);
            let blocked =
                !map.contains(p) || map.occ.get_pixel(c as u32, r as u32).0[0] != OCC_FREE;
            if !blocked {
                continue;
            }
            // Nearest point of the cell's square to the centre.
            let corner = t.pixel_to_world(p);
            let nx = x.clamp(corner.x, corner.x + s);
            let nz = z.clamp(corner.y, corner.y + s);
            if (nx - x).hypot(nz - z) < radius {
                return true;
            }
        }
    }
    false
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A small valid map: a free room with a wall border, coloured by position.
    pub fn sample_map(w: u32, h: u32) -> TopDownMap {
        let sem = GrayImage::from_fn(w, h, |x, y| {
            Luma([if x == 0 || y == 0 || x == w - 1 || y == h - 1 {
                1
            } else if (x + y) % 7 == 0 {
                5
            } else {
                FLOOR
            }])
        });
        let occ = TopDownMap::occupancy_from_semantics(&sem);
        let rgb = RgbImage::from_fn(w, h, |x, y| Rgb([(x * 3) as u8, (y * 5) as u8, 77]));
        let meta = MapMeta {
            meters_per_pixel: 0.05,
            origin_x: -1.0,
            origin_z: 2.5,
            width: w,
            height: h,
            floor_y: 0.0,
        };
        TopDownMap::new(meta, rgb, sem, occ).unwrap()
    }

    #[test]
    fn validation_names_the_problem() {
        let good = sample_map(20, 10);
        let mut m = good.clone();
        m.meta.meters_per_pixel = 0.0;
        assert_eq!(m.validate(), Err(MapError::BadScale(0.0)));
        m.meta.meters_per_pixel = f64::NAN;
        assert!(matches!(m.validate(), Err(MapError::BadScale(v)) if v.is_nan()));
        let mut m = good.clone();
        m.sem.put_pixel(3, 4, Luma([41]));
        assert_eq!(
            m.validate(),
            Err(MapError::ClassOutOfRange {
                row: 4,
                col: 3,
                value: 41
            })
        );
        let mut m = good.clone();
        m.occ.put_pixel(5, 2, Luma([128]));
        assert_eq!(
            m.validate(),
            Err(MapError::OccupancyValue {
                row: 2,
                col: 5,
                value: 128
            })
        );
        let mut m = good.clone();
        m.occ.put_pixel(5, 2, Luma([OCC_UNKNOWN]));
        assert_eq!(m.validate(), Ok(()), "unknown is a valid state");
        assert!(!m.is_observed(Pixel::new(2, 5)) && !m.is_free(Pixel::new(2, 5)));
        assert!(m.is_observed(Pixel::new(2, 6)));
        let mut m = good.clone();
        m.occ = GrayImage::new(20, 11);
        assert!(matches!(
            m.validate(),
            Err(MapError::SizeMismatch { layer: "occ", .. })
        ));
    }

    #[test]
    fn a_resampled_cell_is_an_obstacle_if_any_source_is_then_unknown_if_any_is() {
        let mut m = sample_map(40, 40);
        m.occ = GrayImage::from_pixel(40, 40, Luma([OCC_FREE]));
        // Cell (5, 5) of a 2× downsample covers source rows and columns 10..12.
        m.occ.put_pixel(10, 10, Luma([OCC_UNKNOWN]));
        // Cell (5, 6) covers columns 12..14: one unknown, one obstacle.
        m.occ.put_pixel(12, 10, Luma([OCC_UNKNOWN]));
        m.occ.put_pixel(13, 11, Luma([OCC_OBSTACLE]));
        let half = m.resample_square(20).unwrap();
        let at = |r, c| half.occupancy_at(Pixel::new(r, c));
        assert_eq!(at(5, 5), Some(Occupancy::Unknown));
        assert_eq!(at(5, 6), Some(Occupancy::Obstacle));
        assert_eq!(at(5, 4), Some(Occupancy::Free));
    }

    #[test]
    fn resampling_keeps_an_exact_transform() {
        let m = sample_map(60, 40);
        // 60 → 40 (factor 1.5): no target cell centre falls on a source cell border.
        let r = m.resample_square(40).unwrap();
        assert_eq!((r.width(), r.height()), (40, 40));
        assert!((r.meta.meters_per_pixel - 0.075).abs() < 1e-12);
        let (t_old, t_new) = (m.transform(), r.transform());
        // Every target cell holds the class of the source cell under its centre, and is free
        // only if all source cells it overlaps are.
        for row in 0..40 {
            for col in 0..40 {
                let p = Pixel::new(row, col);
                let w = t_new.pixel_center_to_world(p);
                let src = t_old.world_to_pixel(w.x, w.y);
                let expect = m.class_at(src).unwrap_or(0);
                assert_eq!(r.class_at(p), Some(expect), "cell {p:?}");
                // Target cell i covers source [1.5·i, 1.5·(i + 1)).
                let cover = |i: i64| (3 * i) / 2..(3 * (i + 1) + 1) / 2;
                let all_free =
                    cover(row).all(|sr| cover(col).all(|sc| m.is_free(Pixel::new(sr, sc))));
                assert_eq!(r.is_free(p), all_free, "cell {p:?}");
            }
        }
        // A one-cell wall survives a 2× downsample.
        let mut walled = sample_map(40, 40);
        for y in 1..39 {
            walled.sem.put_pixel(21, y, Luma([1]));
            walled.occ.put_pixel(21, y, Luma([OCC_OBSTACLE]));
        }
        let half = walled.resample_square(20).unwrap();
        assert!((1..19).all(|row| !half.is_free(Pixel::new(row, 10))));
        // Bilinear RGB on a linear ramp: target cell 5 centres at source 8.25, i.e. 7.75
        // between the centres of cells 7 and 8.
        let px = r.rgb.get_pixel(5, 5).0;
        assert_eq!(px[0], (7.75f64 * 3.0).round() as u8);
        assert_eq!(px[1], (7.75f64 * 5.0).round() as u8);
        // Upsampling works too and padding is void / obstacle.
        let up = m.resample_square(120).unwrap();
        assert_eq!(up.class_at(Pixel::new(100, 10)), Some(0));
        assert!(!up.is_free(Pixel::new(100, 10)));
        assert_eq!(m.resample_square(0), Err(MapError::BadGrid(0)));
    }
}
