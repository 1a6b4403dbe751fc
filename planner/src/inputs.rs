//! Network inputs from the project's types: a map on the model grid becomes the RGB,
//! occupancy and semantic tensors, a start pose the normalised grid position and the
//! quaternion.

use crate::model::ModelInput;
use crate::text::TextFeatures;
use candle_core::{Device, Result, Tensor};
use navone_runtime::extent::house_extent;
use navone_runtime::map::{OCC_FREE, OCC_UNKNOWN};
use navone_runtime::VOID;
use navone_runtime::{MapError, Pose, TopDownMap};

/// How far the network's view of a map reaches past the house's floor, m: a generated map's
/// margin (0.6 m) and its outer walls, so that a generated map is seen whole and any other
/// map (a robot's, with a wide unknown border and specks far out) at the same scale.
pub const HOUSE_MARGIN_M: f64 = 0.7;

/// Pieces of floor smaller than this do not widen the view, m² (floor seen through a door or
/// matched wrongly, far from the rest).
pub const MIN_FLOOR_PIECE_M2: f64 = 1.0;

/// `map` as the network sees it: cropped to the house ([`house_extent`]: its floor and
/// [`HOUSE_MARGIN_M`] round it) and resampled to a `size`² grid.
pub fn model_grid(map: &TopDownMap, size: u32) -> std::result::Result<TopDownMap, MapError> {
    match house_extent(map, HOUSE_MARGIN_M, MIN_FLOOR_PIECE_M2) {
        Some(r) if (r.width(), r.height()) != (map.width(), map.height()) => {
            map.crop(r)?.resample_square(size)
        }
        _ => map.resample_square(size),
    }
}

/// Map layers of one sample: `rgb [3, H, W]` in [0, 1], `occ [1, H, W]`, `sem [H, W]` u32.
pub struct MapTensors {
    pub rgb: Tensor,
    pub occ: Tensor,
    pub sem: Tensor,
}

/// Map layers as plain vectors: RGB channel-first in [0, 1], occupancy 1 free / 0
/// obstacle, semantic ids; row-major.
#[derive(Debug, Clone)]
pub struct MapLayers {
    pub width: usize,
    pub height: usize,
    pub rgb: Vec<f32>,
    pub occ: Vec<f32>,
    pub sem: Vec<u32>,
}

impl MapLayers {
    /// The layers of `map`; an unknown cell is the paper's void whatever its layers hold:
    /// black, class void, not free.
    pub fn from_map(map: &TopDownMap) -> Self {
        let (w, h) = (map.width() as usize, map.height() as usize);
        let occ = map.occ.as_raw();
        let mut rgb = vec![0f32; 3 * w * h];
        for (i, p) in map.rgb.pixels().enumerate() {
            if occ[i] != OCC_UNKNOWN {
                for k in 0..3 {
                    rgb[k * w * h + i] = p.0[k] as f32 / 255.0;
                }
            }
        }
        let sem = map.sem.as_raw().iter().zip(occ);
        Self {
            width: w,
            height: h,
            rgb,
            occ: occ.iter().map(|&v| f32::from(v == OCC_FREE)).collect(),
            sem: sem
                .map(|(&c, &o)| if o == OCC_UNKNOWN { VOID } else { c } as u32)
                .collect(),
        }
    }
}

impl MapTensors {
    pub fn from_layers(l: MapLayers, device: &Device) -> Result<Self> {
        let (w, h) = (l.width, l.height);
        Ok(Self {
            rgb: Tensor::from_vec(l.rgb, (3, h, w), device)?,
            occ: Tensor::from_vec(l.occ, (1, h, w), device)?,
            sem: Tensor::from_vec(l.sem, (h, w), device)?,
        })
    }

    pub fn from_map(map: &TopDownMap, device: &Device) -> Result<Self> {
        Self::from_layers(MapLayers::from_map(map), device)
    }
}

/// The start pose as the network sees it: `(column + 0.5, row + 0.5) / grid` of the start
/// cell on `map`'s grid, and the quaternion `[x, y, z, w]`.
pub fn pose_features(map: &TopDownMap, start: &Pose) -> ([f32; 2], [f32; 4]) {
    let (r, c) = map
        .transform()
        .world_to_continuous(start.position.x, start.position.z);
    let q = start.rotation_xyzw();
    (
        [
            (c / map.width() as f64) as f32,
            (r / map.height() as f64) as f32,
        ],
        [q[0] as f32, q[1] as f32, q[2] as f32, q[3] as f32],
    )
}

/// Stacks samples into a batch.
pub fn batch(
    maps: &[&MapTensors],
    poses: &[([f32; 2], [f32; 4])],
    text: &TextFeatures,
    device: &Device,
) -> Result<ModelInput> {
    let stack = |f: &dyn Fn(&MapTensors) -> &Tensor| {
        Tensor::stack(&maps.iter().map(|m| f(m)).collect::<Vec<_>>(), 0)
    };
    let position: Vec<f32> = poses.iter().flat_map(|p| p.0).collect();
    let rotation: Vec<f32> = poses.iter().flat_map(|p| p.1).collect();
    Ok(ModelInput {
        rgb: stack(&|m| &m.rgb)?,
        occ: stack(&|m| &m.occ)?,
        sem: stack(&|m| &m.sem)?,
        position: Tensor::from_vec(position, (poses.len(), 2), device)?,
        rotation: Tensor::from_vec(rotation, (poses.len(), 4), device)?,
        text: text.tokens.clone(),
        text_mask: text.mask.clone(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::{GrayImage, Luma, Rgb, RgbImage};
    use navone_runtime::map::OCC_OBSTACLE;
    use navone_runtime::{MapMeta, FLOOR};

    /// A generated-looking house: free floor in walls two cells thick and the generator's
    /// 0.6 m of void outside, `w × h` cells of 5 cm, its origin at `(x, z)` and, with
    /// `border`, that many unknown cells more on every side and a free speck in the corner.
    fn house(w: u32, h: u32, (x, z): (f64, f64), border: u32) -> TopDownMap {
        let (bw, bh) = (w + 2 * border, h + 2 * border);
        let mut meta = MapMeta::at_origin(bw, bh, 0.05);
        (meta.origin_x, meta.origin_z) = (x - border as f64 * 0.05, z - border as f64 * 0.05);
        let class = |c: u32, r: u32| {
            let inside = |lo: u32, n: u32, v: u32| v >= border + lo && v < border + n - lo;
            match (
                inside(14, w, c) && inside(14, h, r),
                inside(12, w, c) && inside(12, h, r),
            ) {
                (true, _) => (FLOOR, OCC_FREE),
                (false, true) => (1, OCC_OBSTACLE),
                _ if border > 0 && (c, r) == (1, 1) => (FLOOR, OCC_FREE),
                _ if border > 0 && (c < border || r < border) => (VOID, OCC_UNKNOWN),
                _ if border > 0 && (c >= border + w || r >= border + h) => (VOID, OCC_UNKNOWN),
                _ => (VOID, OCC_OBSTACLE),
            }
        };
        let sem = GrayImage::from_fn(bw, bh, |c, r| Luma([class(c, r).0]));
        let occ = GrayImage::from_fn(bw, bh, |c, r| Luma([class(c, r).1]));
        let rgb = RgbImage::from_fn(bw, bh, |c, r| {
            Rgb([
                c.wrapping_sub(border) as u8,
                r.wrapping_sub(border) as u8,
                7,
            ])
        });
        TopDownMap::new(meta, rgb, sem, occ).unwrap()
    }

    #[test]
    fn the_network_sees_a_generated_map_whole_and_a_wider_one_cropped_to_the_same_house() {
        let generated = house(90, 70, (-2.0, 1.0), 0);
        let seen = model_grid(&generated, 32).unwrap();
        assert_eq!(seen, generated.resample_square(32).unwrap());
        // The same house in a map three times as wide, unknown round it, with a speck of
        // floor seen far out: the network sees exactly what it saw of the generated map.
        let built = house(90, 70, (-2.0, 1.0), 90);
        assert_eq!(model_grid(&built, 32).unwrap(), seen);
        assert_ne!(built.resample_square(32).unwrap(), seen);
    }

    #[test]
    fn an_unknown_cell_is_void_whatever_its_layers_hold() {
        let meta = MapMeta::at_origin(2, 1, 0.1);
        let rgb = RgbImage::from_pixel(2, 1, Rgb([200, 100, 50]));
        let sem = GrayImage::from_pixel(2, 1, Luma([FLOOR]));
        let occ = GrayImage::from_fn(2, 1, |x, _| Luma([[OCC_FREE, OCC_UNKNOWN][x as usize]]));
        let l = MapLayers::from_map(&TopDownMap::new(meta, rgb, sem, occ).unwrap());
        assert_eq!(l.occ, [1.0, 0.0]);
        assert_eq!(l.sem, [FLOOR as u32, VOID as u32]);
        assert_eq!(
            [l.rgb[0], l.rgb[2], l.rgb[4]],
            [200.0 / 255.0, 100.0 / 255.0, 50.0 / 255.0]
        );
        assert_eq!([l.rgb[1], l.rgb[3], l.rgb[5]], [0.0; 3]);
    }
}
