//! A whole synthetic house: floor plan, furniture and look, rasterised into the three
//! top-down layers of a scene folder; `layout.ron` beside them keeps the geometry (rooms,
//! doors, objects with heights) for the renderer and the instruction writer.

use crate::furnish::{furnish, Object};
use crate::layout::{generate_plan, FloorPlan, METERS_PER_PIXEL};
use crate::paint::{draw_style, paint, Style};
use crate::rect::Rect;
use image::{GrayImage, Luma};
use navone_runtime::categories::{FLOOR, VOID, WALL};
use navone_runtime::ron_file::{read_ron, write_ron, RonFileError};
use navone_runtime::{MapMeta, TopDownMap};
use rand::Rng;
use serde::{Deserialize, Serialize};
use std::path::Path;

pub const LAYOUT_FILE: &str = "layout.ron";
const DOOR: u8 = 4;
const WINDOW: u8 = 9;
const BLINDS: u8 = 32;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct House {
    pub name: String,
    /// World position of the map's top-left corner.
    pub origin_x: f64,
    pub origin_z: f64,
    pub plan: FloorPlan,
    pub objects: Vec<Object>,
    pub style: Style,
}

/// The rasterised house.
pub struct Raster {
    pub map: TopDownMap,
    /// Room id per cell (row-major), -1 outside every room.
    pub rooms: Vec<i16>,
}

impl House {
    /// Draws a house with 4–12 rooms; retries floor plans until one connects.
    pub fn generate(rng: &mut impl Rng, name: &str) -> House {
        let plan = loop {
            let n = rng.random_range(4..=12);
            if let Some(p) = generate_plan(rng, n) {
                break p;
            }
        };
        let objects = furnish(rng, &plan);
        let kinds: Vec<_> = plan.rooms.iter().map(|r| r.kind).collect();
        let style = draw_style(rng, &kinds);
        let round = |v: f64| (v * 1000.0).round() / 1000.0;
        let origin_x =
            round(-(plan.width as f64) * METERS_PER_PIXEL / 2.0 + rng.random_range(-3.0..3.0));
        let origin_z =
            round(-(plan.height as f64) * METERS_PER_PIXEL / 2.0 + rng.random_range(-3.0..3.0));
        House {
            name: name.to_owned(),
            origin_x,
            origin_z,
            plan,
            objects,
            style,
        }
    }

    pub fn meta(&self) -> MapMeta {
        MapMeta {
            meters_per_pixel: METERS_PER_PIXEL,
            origin_x: self.origin_x,
            origin_z: self.origin_z,
            width: self.plan.width as u32,
            height: self.plan.height as u32,
            floor_y: 0.0,
        }
    }

    /// Room id per cell, -1 outside the house.
    pub fn room_grid(&self) -> Vec<i16> {
        let (w, h) = (self.plan.width, self.plan.height);
        let mut grid = vec![-1i16; (w * h) as usize];
        for room in &self.plan.rooms {
            for (r, c) in room.rect.cells() {
                grid[(r * w + c) as usize] = room.id as i16;
            }
        }
        grid
    }

    /// Rasterises the semantic layer (walls where rooms meet or the house ends, doors cut
    /// open with jambs, windows, objects), derives occupancy from it and paints RGB.
    pub fn rasterize(&self) -> Raster {
        let (w, h) = (self.plan.width, self.plan.height);
        let rooms = self.room_grid();
        let at = |r: i32, c: i32| {
            if r < 0 || c < 0 || r >= h || c >= w {
                -1
            } else {
                rooms[(r * w + c) as usize]
            }
        };
        let mut sem = GrayImage::from_pixel(w as u32, h as u32, Luma([VOID]));
        for r in 0..h {
            for c in 0..w {
                let me = at(r, c);
                let mut boundary = false;
                let mut near_house = me >= 0;
                for dr in -1..=1 {
                    for dc in -1..=1 {
                        let o = at(r + dr, c + dc);
                        boundary |= o != me;
                        near_house |= o >= 0;
                    }
                }
                let class = match (me >= 0, boundary, near_house) {
                    (true, false, _) => FLOOR,
                    (_, true, true) => WALL,
                    _ => VOID,
                };
                sem.put_pixel(c as u32, r as u32, Luma([class]));
            }
        }
        let mut fill = |rect: &Rect, class: u8| {
            for (r, c) in rect.cells() {
                if r >= 0 && c >= 0 && r < h && c < w {
                    sem.put_pixel(c as u32, r as u32, Luma([class]));
                }
            }
        };
        for win in &self.plan.windows {
            fill(&win.rect, if win.blinds { BLINDS } else { WINDOW });
        }
        for d in &self.plan.doors {
            fill(&d.opening, FLOOR);
            let o = d.opening;
            let (a, b) = if d.horizontal_wall {
                (
                    Rect::new(o.r0, o.c0 - 1, o.r1, o.c0),
                    Rect::new(o.r0, o.c1, o.r1, o.c1 + 1),
                )
            } else {
                (
                    Rect::new(o.r0 - 1, o.c0, o.r0, o.c1),
                    Rect::new(o.r1, o.c0, o.r1 + 1, o.c1),
                )
            };
            fill(&a, DOOR);
            fill(&b, DOOR);
        }
        for pass_on_top in [false, true] {
            for o in self
                .objects
                .iter()
                .filter(|o| o.on_top_of.is_some() == pass_on_top)
            {
                fill(&o.rect, o.category);
            }
        }
        let occ = TopDownMap::occupancy_from_semantics(&sem);
        let rgb = paint(&self.style, &self.objects, &sem, &rooms);
        let map = TopDownMap::new(self.meta(), rgb, sem, occ)
            .expect("a rasterised house is a valid map by construction");
        Raster { map, rooms }
    }

    pub fn save_layout(&self, scene_dir: &Path) -> Result<(), RonFileError> {
        write_ron(&scene_dir.join(LAYOUT_FILE), self)
    }

    pub fn load_layout(scene_dir: &Path) -> Result<House, RonFileError> {
        read_ron(&scene_dir.join(LAYOUT_FILE))
    }
}
