//! The house as a solid for the egocentric renderer: every map cell is a box from the floor
//! to its height (0 for floor cells, the ceiling height for walls, doors' jambs and windows,
//! each object's own height from `layout.ron`), with the cell's semantic class and top-down
//! colour; a ceiling closes the house.

use crate::house::House;
use navone_runtime::{TopDownMap, FLOOR, VOID, WALL};

/// MP3D-41 id of the ceiling.
pub const CEILING: u8 = 17;
const DOOR: u8 = 4;
const WINDOW: u8 = 9;
const BLINDS: u8 = 32;
/// Height given to a non-floor cell that no object of the layout covers, m.
const UNLISTED_HEIGHT: f32 = 1.0;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Column {
    /// Height of the cell's top above the floor, m (0 for floor).
    pub height: f32,
    pub label: u8,
    pub color: [u8; 3],
}

pub struct Solid {
    pub map: TopDownMap,
    pub ceiling_m: f32,
    pub ceiling_color: [u8; 3],
    /// Salt of the surface texture.
    pub salt: u32,
    columns: Vec<Column>,
}

impl Solid {
    pub fn new(map: TopDownMap, house: &House, ceiling_m: f32) -> Self {
        let (w, h) = (map.width() as usize, map.height() as usize);
        let mut heights = vec![0f32; w * h];
        for o in &house.objects {
            for (r, c) in o.rect.cells() {
                if r >= 0 && c >= 0 && (r as usize) < h && (c as usize) < w {
                    let i = r as usize * w + c as usize;
                    heights[i] = heights[i].max(o.height_m);
                }
            }
        }
        let columns = (0..w * h)
            .map(|i| {
                let (r, c) = ((i / w) as u32, (i % w) as u32);
                let label = map.sem.get_pixel(c, r).0[0];
                let height = match label {
                    FLOOR => 0.0,
                    VOID | WALL | DOOR | WINDOW | BLINDS => ceiling_m,
                    _ if heights[i] > 0.0 => heights[i],
                    _ => UNLISTED_HEIGHT,
                };
                Column {
                    height,
                    label,
                    color: map.rgb.get_pixel(c, r).0,
                }
            })
            .collect();
        let g = house.style.gains;
        let ceiling_color = [235.0 * g[0], 232.0 * g[1], 225.0 * g[2]].map(|v| v.min(255.0) as u8);
        Self {
            map,
            ceiling_m,
            ceiling_color,
            salt: house.style.salt,
            columns,
        }
    }

    /// The column at `(row, col)`; `None` outside the map.
    #[inline]
    pub fn column(&self, row: i64, col: i64) -> Option<&Column> {
        let (w, h) = (self.map.width() as i64, self.map.height() as i64);
        (row >= 0 && col >= 0 && row < h && col < w)
            .then(|| &self.columns[(row * w + col) as usize])
    }
}
