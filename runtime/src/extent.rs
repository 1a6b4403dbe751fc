//! Where the house lies in a map: the bounding box of its floor, grown by a margin, and the
//! map cropped to it. A generated map is the house plus a fixed margin; a map a robot
//! builds (or a SLAM system's, a ROS map server's) is often much larger than what it saw,
//! with a wide unknown border and stray specks far out. Resampled to a model grid as it is,
//! such a map shows the house at a fraction of the size the network learned it at.

use crate::map::{MapError, MapMeta, TopDownMap, OCC_FREE};
use image::{GrayImage, Luma, RgbImage};
use imageproc::region_labelling::{connected_components, Connectivity};

/// A rectangle of cells: rows `r0..r1`, columns `c0..c1` (ends excluded).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CellRect {
    pub r0: u32,
    pub c0: u32,
    pub r1: u32,
    pub c1: u32,
}

/// The bounding box of `map`'s free cells that lie in 8-connected pieces of at least
/// `min_piece_m2` (specks of floor seen far out, through a door or a window, or matched
/// wrongly, do not count), grown by `margin_m` on every side and clipped to the map; `None`
/// when no piece is large enough.
pub fn house_extent(map: &TopDownMap, margin_m: f64, min_piece_m2: f64) -> Option<CellRect> {
    let (w, h) = (map.width(), map.height());
    let cell_m2 = map.meta.meters_per_pixel.powi(2);
    let min_cells = (min_piece_m2 / cell_m2).ceil().max(1.0) as usize;
    let free = GrayImage::from_fn(w, h, |c, r| {
        Luma([u8::from(map.occ.get_pixel(c, r).0[0] == OCC_FREE)])
    });
    let labels = connected_components(&free, Connectivity::Eight, Luma([0u8]));
    let pieces = labels.pixels().map(|l| l.0[0]).max().unwrap_or(0) as usize;
    let none = CellRect {
        r0: u32::MAX,
        c0: u32::MAX,
        r1: 0,
        c1: 0,
    };
    // Per piece (label 1..), its cell count and bounding box.
    let mut extent = vec![(0usize, none); pieces + 1];
    for (c, r, l) in labels.enumerate_pixels() {
        let (count, rect) = &mut extent[l.0[0] as usize];
        *count += 1;
        *rect = rect.including(r, c);
    }
    let bbox = extent[1..]
        .iter()
        .filter(|(count, _)| *count >= min_cells)
        .map(|&(_, rect)| rect)
        .reduce(|a, b| a.union(&b));
    let grow = (margin_m / map.meta.meters_per_pixel).round() as u32;
    bbox.map(|b| CellRect {
        r0: b.r0.saturating_sub(grow),
        c0: b.c0.saturating_sub(grow),
        r1: (b.r1 + grow).min(h),
        c1: (b.c1 + grow).min(w),
    })
}

impl CellRect {
    fn including(self, r: u32, c: u32) -> Self {
        Self {
            r0: self.r0.min(r),
            c0: self.c0.min(c),
            r1: self.r1.max(r + 1),
            c1: self.c1.max(c + 1),
        }
    }

    fn union(&self, o: &Self) -> Self {
        Self {
            r0: self.r0.min(o.r0),
            c0: self.c0.min(o.c0),
            r1: self.r1.max(o.r1),
            c1: self.c1.max(o.c1),
        }
    }

    pub fn width(&self) -> u32 {
        self.c1 - self.c0
    }

    pub fn height(&self) -> u32 {
        self.r1 - self.r0
    }
}

impl TopDownMap {
    /// The cells of `rect` as a map of their own, its origin moved so that every cell keeps
    /// its place in the world.
    pub fn crop(&self, rect: CellRect) -> Result<TopDownMap, MapError> {
        let empty = rect.c1 <= rect.c0 || rect.r1 <= rect.r0;
        if empty || rect.c1 > self.width() || rect.r1 > self.height() {
            return Err(MapError::BadCrop {
                rect: format!(
                    "rows {}..{}, columns {}..{}",
                    rect.r0, rect.r1, rect.c0, rect.c1
                ),
                width: self.width(),
                height: self.height(),
            });
        }
        let (x, y, w, h) = (rect.c0, rect.r0, rect.width(), rect.height());
        let gray = |img: &GrayImage| image::imageops::crop_imm(img, x, y, w, h).to_image();
        let rgb: RgbImage = image::imageops::crop_imm(&self.rgb, x, y, w, h).to_image();
        let m = self.meta.meters_per_pixel;
        let meta = MapMeta {
            origin_x: self.meta.origin_x + x as f64 * m,
            origin_z: self.meta.origin_z + y as f64 * m,
            width: w,
            height: h,
            ..self.meta
        };
        TopDownMap::new(meta, rgb, gray(&self.sem), gray(&self.occ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::{OCC_OBSTACLE, OCC_UNKNOWN};

    /// A 40 × 30 map, unknown but for a free room at rows 10..20, columns 5..25 in walls,
    /// and one free speck at (2, 38).
    fn room_in_a_wide_border() -> TopDownMap {
        let meta = MapMeta::at_origin(40, 30, 0.1);
        let occ = GrayImage::from_fn(40, 30, |c, r| {
            let inside = (10..20).contains(&r) && (5..25).contains(&c);
            let wall = (9..21).contains(&r) && (4..26).contains(&c);
            Luma([match (inside, wall, (r, c) == (2, 38)) {
                (true, _, _) | (_, _, true) => OCC_FREE,
                (false, true, _) => OCC_OBSTACLE,
                _ => OCC_UNKNOWN,
            }])
        });
        let sem = GrayImage::from_fn(40, 30, |c, r| Luma([((r * 40 + c) % 41) as u8]));
        let rgb = RgbImage::new(40, 30);
        TopDownMap::new(meta, rgb, sem, occ).unwrap()
    }

    #[test]
    fn the_extent_is_the_floor_grown_by_the_margin_without_specks_of_floor() {
        let map = room_in_a_wide_border();
        let rect = house_extent(&map, 0.2, 0.05).unwrap();
        assert_eq!(
            rect,
            CellRect {
                r0: 8,
                c0: 3,
                r1: 22,
                c1: 27
            }
        );
        // A speck counts once it is large enough, and the margin stops at the map's edge.
        let rect = house_extent(&map, 0.5, 0.01).unwrap();
        assert_eq!((rect.r0, rect.c0, rect.r1, rect.c1), (0, 0, 25, 40));
        assert_eq!(house_extent(&map, 0.2, 10.0), None);
    }

    #[test]
    fn a_crop_keeps_every_cell_where_it_is_in_the_world() {
        let map = room_in_a_wide_border();
        let rect = house_extent(&map, 0.2, 0.05).unwrap();
        let crop = map.crop(rect).unwrap();
        assert_eq!((crop.width(), crop.height()), (24, 14));
        for (r, c) in [(0u32, 0u32), (5, 7), (13, 23)] {
            let src = crate::geometry::Pixel::new((r + 8) as i64, (c + 3) as i64);
            let p = map.transform().pixel_center_to_world(src);
            let back = crop.transform().world_to_pixel(p.x, p.y);
            assert_eq!((back.row, back.col), (r as i64, c as i64));
            assert_eq!(crop.sem.get_pixel(c, r), map.sem.get_pixel(c + 3, r + 8));
            assert_eq!(crop.occ.get_pixel(c, r), map.occ.get_pixel(c + 3, r + 8));
        }
        let outside = CellRect {
            r0: 0,
            c0: 30,
            r1: 5,
            c1: 41,
        };
        let err = map.crop(outside).unwrap_err().to_string();
        assert!(
            err.contains("columns 30..41") && err.contains("40"),
            "{err}"
        );
        // Rows that run backwards: refused, not wrapped round.
        let backwards = CellRect {
            r0: 5,
            c0: 2,
            r1: 2,
            c1: 8,
        };
        assert!(map.crop(backwards).is_err());
    }
}
