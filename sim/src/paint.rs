//! The RGB layer: per-house palette shifts, per-room floor materials (wood planks, tiles,
//! carpet) with texture noise, and object colours that vary per instance, so that the RGB
//! map carries appearance rather than being a recolouring of the semantic map.

use crate::furnish::Object;
use crate::layout::px;
use crate::palette::{jitter, pick};
use crate::rooms::RoomKind;
use image::{Rgb, RgbImage};
use navone_runtime::categories::{VOID, WALL};
use rand::Rng;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Material {
    /// Planks `size` cells wide; `along_rows` when the planks run down the image.
    Wood {
        size: i32,
        along_rows: bool,
    },
    /// Square tiles of `size` cells with grout lines.
    Tile {
        size: i32,
    },
    Carpet,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FloorStyle {
    pub material: Material,
    pub color: [u8; 3],
}

/// Everything about a house's look that is not geometry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Style {
    /// Per-channel gains applied to every colour of the house.
    pub gains: [f32; 3],
    pub wall: [u8; 3],
    /// One per room, by room id.
    pub floors: Vec<FloorStyle>,
    /// Salt of the texture noise.
    pub salt: u32,
}

/// Draws the look of a house whose plan has `rooms`.
pub fn draw_style(rng: &mut impl Rng, kinds: &[RoomKind]) -> Style {
    const WALLS: &[[u8; 3]] = &[
        [200, 200, 195],
        [180, 175, 170],
        [215, 210, 200],
        [160, 165, 170],
    ];
    const WOODS: &[[u8; 3]] = &[
        [150, 105, 65],
        [180, 135, 90],
        [120, 85, 55],
        [200, 165, 120],
        [100, 70, 45],
    ];
    const TILES: &[[u8; 3]] = &[
        [210, 210, 205],
        [170, 175, 180],
        [200, 190, 170],
        [120, 130, 140],
        [225, 220, 210],
    ];
    const CARPETS: &[[u8; 3]] = &[
        [140, 130, 120],
        [110, 120, 135],
        [170, 160, 140],
        [130, 100, 100],
        [100, 115, 100],
    ];
    let floors = kinds
        .iter()
        .map(|k| {
            let wet = matches!(
                k,
                RoomKind::Bathroom | RoomKind::Kitchen | RoomKind::LaundryRoom
            );
            let soft = matches!(
                k,
                RoomKind::Bedroom | RoomKind::Office | RoomKind::FamilyRoom | RoomKind::Closet
            );
            let roll: f64 = rng.random();
            let material = if wet || (roll < 0.25 && !soft) {
                Material::Tile {
                    size: rng.random_range(px(0.3)..=px(0.6)),
                }
            } else if soft && roll < 0.5 {
                Material::Carpet
            } else {
                Material::Wood {
                    size: rng.random_range(3..=5),
                    along_rows: rng.random_bool(0.5),
                }
            };
            let base = match material {
                Material::Tile { .. } => pick(rng, TILES),
                Material::Carpet => pick(rng, CARPETS),
                Material::Wood { .. } => pick(rng, WOODS),
            };
            FloorStyle {
                material,
                color: jitter(rng, base, 0.1),
            }
        })
        .collect();
    let wall = pick(rng, WALLS);
    Style {
        gains: [0; 3].map(|_| 1.0 + rng.random_range(-0.12..0.12)),
        wall: jitter(rng, wall, 0.05),
        floors,
        salt: rng.random(),
    }
}

/// Integer hash noise in [0, 1).
pub(crate) fn noise(a: i32, b: i32, salt: u32) -> f32 {
    let mut h = (a as u32).wrapping_mul(0x9E37_79B1)
        ^ (b as u32).wrapping_mul(0x85EB_CA77)
        ^ salt.wrapping_mul(0xC2B2_AE3D);
    h ^= h >> 15;
    h = h.wrapping_mul(0x2C1B_3C6D);
    h ^= h >> 12;
    h = h.wrapping_mul(0x297A_2D39);
    h ^= h >> 15;
    (h >> 8) as f32 / (1u32 << 24) as f32
}

fn shade(c: [u8; 3], k: f32) -> [f32; 3] {
    c.map(|v| v as f32 * k)
}

fn floor_texel(style: &FloorStyle, r: i32, c: i32, salt: u32) -> [f32; 3] {
    match style.material {
        Material::Wood { size, along_rows } => {
            let (across, along) = if along_rows { (c, r) } else { (r, c) };
            let plank = across.div_euclid(size);
            // Planks are 1–2 m long, staggered per row of planks.
            let len = 30 + (noise(plank, 0, salt) * 14.0) as i32;
            let seg = (along + (noise(plank, 1, salt) * len as f32) as i32).div_euclid(len);
            let tone = 0.86 + 0.24 * noise(plank, seg, salt);
            let grain = 0.96 + 0.08 * noise(across, along.div_euclid(3), salt ^ 7);
            let gap = if across.rem_euclid(size) == 0 {
                0.8
            } else {
                1.0
            };
            shade(style.color, tone * grain * gap)
        }
        Material::Tile { size } => {
            if r.rem_euclid(size) == 0 || c.rem_euclid(size) == 0 {
                shade(style.color, 0.72)
            } else {
                let tone = 0.95 + 0.1 * noise(r.div_euclid(size), c.div_euclid(size), salt);
                shade(style.color, tone * (0.97 + 0.06 * noise(r, c, salt ^ 3)))
            }
        }
        Material::Carpet => {
            let blotch = 0.95 + 0.1 * noise(r.div_euclid(8), c.div_euclid(8), salt ^ 11);
            shade(style.color, blotch * (0.88 + 0.24 * noise(r, c, salt ^ 5)))
        }
    }
}

/// Paints the RGB layer of a house in `style` with its `objects` from its rasterised
/// semantic layer and room ids.
pub fn paint(style: &Style, objects: &[Object], sem: &image::GrayImage, rooms: &[i16]) -> RgbImage {
    let (w, h) = sem.dimensions();
    let mut out = vec![[0f32; 3]; (w * h) as usize];
    let salt = style.salt;
    for y in 0..h as i32 {
        for x in 0..w as i32 {
            let i = (y as u32 * w + x as u32) as usize;
            let class = sem.get_pixel(x as u32, y as u32).0[0];
            out[i] = match class {
                VOID => [0.0; 3],
                WALL => shade(style.wall, 0.95 + 0.08 * noise(x, y, salt ^ 13)),
                4 => shade([110, 75, 45], 0.95 + 0.1 * noise(x, y, salt)),
                9 => shade([170, 200, 225], 0.95 + 0.1 * noise(x, y, salt)),
                32 => shade([225, 218, 200], if y % 2 == 0 { 1.0 } else { 0.85 }),
                navone_runtime::FLOOR => {
                    let room = rooms[i];
                    if room >= 0 {
                        floor_texel(
                            &style.floors[room as usize],
                            y,
                            x,
                            salt.wrapping_add(room as u32),
                        )
                    } else {
                        shade(style.wall, 0.9)
                    }
                }
                _ => [0.0; 3], // objects below
            };
        }
    }
    let mut objs: Vec<&Object> = objects.iter().collect();
    objs.sort_by_key(|o| o.on_top_of.is_some());
    for o in objs {
        for (y, x) in o.rect.cells() {
            let i = (y as u32 * w + x as u32) as usize;
            let edge = y == o.rect.r0 || x == o.rect.c0 || y == o.rect.r1 - 1 || x == o.rect.c1 - 1;
            let k = if edge {
                0.75
            } else {
                0.92 + 0.12 * noise(x, y, salt ^ o.id as u32)
            };
            out[i] = shade(o.color, k);
        }
    }
    RgbImage::from_fn(w, h, |x, y| {
        let v = out[(y * w + x) as usize];
        Rgb([0, 1, 2].map(|k| (v[k] * style.gains[k]).round().clamp(0.0, 255.0) as u8))
    })
}
