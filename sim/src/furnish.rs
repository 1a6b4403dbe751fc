//! Furniture: which MP3D-41 objects each room kind holds, where they stand (against a wall,
//! in a corner, in the middle, around or on top of another object), and placement that
//! keeps doors clear and every room walkable.

use crate::layout::{px, FloorPlan, Room};
use crate::palette::object_color;
use crate::rect::Rect;
use crate::rooms::RoomKind;
use image::{GrayImage, Luma};
use imageproc::distance_transform::Norm;
use rand::Rng;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// One object in the house.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Object {
    pub id: usize,
    /// MP3D-41 id.
    pub category: u8,
    pub rect: Rect,
    pub room: usize,
    /// Set for objects lying on another (cushions on a sofa, a sink in a counter).
    pub on_top_of: Option<usize>,
    /// Height of the object's top above the floor, metres (for rendering).
    pub height_m: f32,
    pub color: [u8; 3],
}

#[derive(Debug, Clone, Copy)]
enum Place {
    Wall,
    Corner,
    Center,
    OnTop(u8),
    Around(u8),
}

/// `(category, probability, count range, long side m, short side m, placement, height m)`.
type Rule = (u8, f64, (u32, u32), (f64, f64), (f64, f64), Place, f32);

const CHAIR: u8 = 3;
const TABLE: u8 = 5;
const CABINET: u8 = 7;
const CUSHION: u8 = 8;
const SOFA: u8 = 10;
const BED: u8 = 11;
const CURTAIN: u8 = 12;
const CHEST: u8 = 13;
const PLANT: u8 = 14;
const SINK: u8 = 15;
const TOILET: u8 = 18;
const STOOL: u8 = 19;
const TOWEL: u8 = 20;
const MIRROR: u8 = 21;
const TV: u8 = 22;
const SHOWER: u8 = 23;
const COLUMN: u8 = 24;
const BATHTUB: u8 = 25;
const COUNTER: u8 = 26;
const FIREPLACE: u8 = 27;
const LIGHTING: u8 = 28;
const SHELVING: u8 = 31;
const GYM: u8 = 33;
const SEATING: u8 = 34;
const BOARD: u8 = 35;
const FURNITURE: u8 = 36;
const APPLIANCES: u8 = 37;
const CLOTHES: u8 = 38;
const OBJECTS: u8 = 39;
const MISC: u8 = 40;

use Place::*;

const BEDROOM_RULES: &[Rule] = &[
    (BED, 1.0, (1, 1), (1.9, 2.1), (0.9, 1.6), Wall, 0.6),
    (
        CUSHION,
        0.9,
        (1, 2),
        (0.5, 0.7),
        (0.3, 0.4),
        OnTop(BED),
        0.7,
    ),
    (CHEST, 0.7, (1, 1), (0.8, 1.2), (0.45, 0.55), Wall, 1.0),
    (FURNITURE, 0.5, (1, 1), (1.0, 1.6), (0.55, 0.65), Wall, 2.0),
    (TABLE, 0.6, (1, 2), (0.4, 0.5), (0.4, 0.45), Wall, 0.55),
    (LIGHTING, 0.4, (1, 1), (0.3, 0.35), (0.3, 0.35), Corner, 1.5),
    (CHAIR, 0.3, (1, 1), (0.45, 0.5), (0.45, 0.5), Center, 0.9),
    (CLOTHES, 0.2, (1, 1), (0.8, 1.2), (0.4, 0.5), Wall, 1.5),
    (PLANT, 0.3, (1, 1), (0.35, 0.5), (0.35, 0.5), Corner, 1.0),
    (CURTAIN, 0.3, (1, 1), (1.0, 1.6), (0.1, 0.15), Wall, 2.2),
    (MIRROR, 0.2, (1, 1), (0.5, 0.8), (0.1, 0.1), Wall, 1.8),
];

const BATHROOM_RULES: &[Rule] = &[
    (TOILET, 1.0, (1, 1), (0.65, 0.75), (0.4, 0.5), Wall, 0.75),
    (SINK, 1.0, (1, 1), (0.55, 0.8), (0.4, 0.5), Wall, 0.9),
    (BATHTUB, 0.5, (1, 1), (1.5, 1.7), (0.7, 0.8), Wall, 0.6),
    (SHOWER, 0.6, (1, 1), (0.8, 1.0), (0.8, 0.9), Corner, 2.0),
    (TOWEL, 0.8, (1, 1), (0.5, 0.7), (0.1, 0.15), Wall, 1.2),
    (MIRROR, 0.5, (1, 1), (0.5, 0.8), (0.1, 0.1), Wall, 1.8),
    (CABINET, 0.4, (1, 1), (0.5, 0.8), (0.35, 0.45), Wall, 0.9),
    (OBJECTS, 0.2, (1, 1), (0.3, 0.4), (0.3, 0.4), Corner, 0.5),
];

const KITCHEN_RULES: &[Rule] = &[
    (COUNTER, 1.0, (1, 2), (1.6, 3.0), (0.6, 0.65), Wall, 0.9),
    (
        SINK,
        0.9,
        (1, 1),
        (0.5, 0.7),
        (0.4, 0.45),
        OnTop(COUNTER),
        0.9,
    ),
    (APPLIANCES, 1.0, (1, 2), (0.65, 0.85), (0.6, 0.7), Wall, 1.8),
    (CABINET, 0.7, (1, 2), (0.8, 1.2), (0.5, 0.6), Wall, 0.9),
    (TABLE, 0.5, (1, 1), (1.0, 1.4), (0.7, 0.9), Center, 0.75),
    (
        CHAIR,
        1.0,
        (2, 4),
        (0.42, 0.48),
        (0.42, 0.48),
        Around(TABLE),
        0.9,
    ),
    (STOOL, 0.3, (1, 2), (0.35, 0.4), (0.35, 0.4), Wall, 0.65),
    (PLANT, 0.2, (1, 1), (0.3, 0.4), (0.3, 0.4), Corner, 0.8),
];

const LIVING_ROOM_RULES: &[Rule] = &[
    (SOFA, 1.0, (1, 1), (1.8, 2.4), (0.85, 1.0), Wall, 0.85),
    (
        CUSHION,
        0.8,
        (1, 3),
        (0.4, 0.5),
        (0.35, 0.45),
        OnTop(SOFA),
        0.9,
    ),
    (TV, 0.9, (1, 1), (1.0, 1.5), (0.2, 0.3), Wall, 1.2),
    (TABLE, 0.8, (1, 1), (0.9, 1.2), (0.5, 0.7), Center, 0.45),
    (FIREPLACE, 0.5, (1, 1), (1.2, 1.6), (0.4, 0.6), Wall, 1.1),
    (CHAIR, 0.6, (1, 2), (0.6, 0.8), (0.6, 0.8), Wall, 0.9),
    (PLANT, 0.8, (1, 2), (0.4, 0.6), (0.4, 0.6), Corner, 1.2),
    (LIGHTING, 0.5, (1, 1), (0.3, 0.4), (0.3, 0.4), Corner, 1.6),
    (SHELVING, 0.4, (1, 1), (0.9, 1.5), (0.3, 0.4), Wall, 1.8),
    (SEATING, 0.2, (1, 1), (1.0, 1.4), (0.4, 0.5), Wall, 0.45),
    (CURTAIN, 0.3, (1, 1), (1.2, 2.0), (0.1, 0.15), Wall, 2.2),
    (COLUMN, 0.1, (1, 1), (0.35, 0.45), (0.35, 0.45), Center, 2.5),
];

const DINING_ROOM_RULES: &[Rule] = &[
    (TABLE, 1.0, (1, 1), (1.6, 2.2), (0.9, 1.1), Center, 0.75),
    (
        CHAIR,
        1.0,
        (4, 6),
        (0.42, 0.48),
        (0.42, 0.48),
        Around(TABLE),
        0.9,
    ),
    (CABINET, 0.6, (1, 1), (1.2, 1.8), (0.45, 0.55), Wall, 1.0),
    (PLANT, 0.5, (1, 1), (0.4, 0.5), (0.4, 0.5), Corner, 1.1),
    (LIGHTING, 0.3, (1, 1), (0.3, 0.35), (0.3, 0.35), Corner, 1.6),
];

const HALLWAY_RULES: &[Rule] = &[
    (TABLE, 0.3, (1, 1), (0.8, 1.1), (0.3, 0.35), Wall, 0.8),
    (PLANT, 0.4, (1, 1), (0.35, 0.45), (0.35, 0.45), Corner, 1.0),
    (SEATING, 0.2, (1, 1), (0.9, 1.2), (0.35, 0.4), Wall, 0.45),
];

const OFFICE_RULES: &[Rule] = &[
    (TABLE, 1.0, (1, 1), (1.2, 1.6), (0.6, 0.8), Wall, 0.75),
    (
        CHAIR,
        1.0,
        (1, 1),
        (0.5, 0.6),
        (0.5, 0.6),
        Around(TABLE),
        1.0,
    ),
    (TV, 0.5, (1, 1), (0.5, 0.7), (0.2, 0.25), OnTop(TABLE), 1.1),
    (SHELVING, 0.8, (1, 2), (0.8, 1.2), (0.3, 0.4), Wall, 1.9),
    (CABINET, 0.4, (1, 1), (0.5, 0.7), (0.45, 0.55), Wall, 0.8),
    (BOARD, 0.3, (1, 1), (0.9, 1.4), (0.1, 0.15), Wall, 1.6),
    (PLANT, 0.4, (1, 1), (0.35, 0.45), (0.35, 0.45), Corner, 1.0),
];

const CLOSET_RULES: &[Rule] = &[
    (SHELVING, 0.9, (1, 2), (0.8, 1.4), (0.35, 0.45), Wall, 1.9),
    (CLOTHES, 0.8, (1, 2), (0.8, 1.2), (0.4, 0.55), Wall, 1.6),
    (OBJECTS, 0.5, (1, 1), (0.35, 0.5), (0.35, 0.5), Corner, 0.5),
];

const LAUNDRY_ROOM_RULES: &[Rule] = &[
    (APPLIANCES, 1.0, (1, 2), (0.6, 0.7), (0.6, 0.65), Wall, 0.9),
    (SINK, 0.5, (1, 1), (0.5, 0.6), (0.45, 0.5), Wall, 0.9),
    (CABINET, 0.6, (1, 1), (0.8, 1.2), (0.4, 0.5), Wall, 1.0),
    (CLOTHES, 0.4, (1, 1), (0.6, 0.9), (0.4, 0.5), Wall, 1.4),
    (OBJECTS, 0.4, (1, 1), (0.4, 0.5), (0.4, 0.5), Corner, 0.5),
];

const ENTRYWAY_RULES: &[Rule] = &[
    (SEATING, 0.6, (1, 1), (0.9, 1.2), (0.35, 0.4), Wall, 0.45),
    (CABINET, 0.6, (1, 1), (0.8, 1.2), (0.3, 0.4), Wall, 1.0),
    (CLOTHES, 0.5, (1, 1), (0.5, 0.6), (0.5, 0.6), Corner, 1.7),
    (MIRROR, 0.4, (1, 1), (0.6, 0.9), (0.1, 0.1), Wall, 1.8),
    (PLANT, 0.5, (1, 1), (0.35, 0.45), (0.35, 0.45), Corner, 1.0),
    (MISC, 0.3, (1, 1), (0.3, 0.4), (0.3, 0.4), Corner, 0.4),
];

const GYM_RULES: &[Rule] = &[
    (GYM, 1.0, (1, 3), (1.4, 2.0), (0.7, 0.9), Wall, 1.3),
    (MIRROR, 0.6, (1, 1), (1.2, 2.0), (0.1, 0.1), Wall, 2.0),
    (STOOL, 0.4, (1, 2), (0.35, 0.4), (0.35, 0.4), Corner, 0.5),
    (OBJECTS, 0.5, (1, 1), (0.5, 0.8), (0.4, 0.5), Corner, 0.3),
];

const FAMILY_ROOM_RULES: &[Rule] = &[
    (SOFA, 1.0, (1, 2), (1.6, 2.2), (0.8, 0.95), Wall, 0.85),
    (
        CUSHION,
        0.7,
        (1, 2),
        (0.4, 0.5),
        (0.35, 0.45),
        OnTop(SOFA),
        0.9,
    ),
    (TV, 0.8, (1, 1), (1.0, 1.4), (0.2, 0.3), Wall, 1.2),
    (TABLE, 0.6, (1, 1), (0.8, 1.1), (0.5, 0.6), Center, 0.45),
    (SHELVING, 0.5, (1, 1), (0.9, 1.4), (0.3, 0.4), Wall, 1.8),
    (SEATING, 0.4, (1, 1), (0.6, 0.8), (0.6, 0.8), Corner, 0.5),
    (PLANT, 0.5, (1, 1), (0.4, 0.5), (0.4, 0.5), Corner, 1.0),
];

/// The furniture rules of each room kind.
fn rules(kind: RoomKind) -> &'static [Rule] {
    match kind {
        RoomKind::Bedroom => BEDROOM_RULES,
        RoomKind::Bathroom => BATHROOM_RULES,
        RoomKind::Kitchen => KITCHEN_RULES,
        RoomKind::LivingRoom => LIVING_ROOM_RULES,
        RoomKind::DiningRoom => DINING_ROOM_RULES,
        RoomKind::Hallway => HALLWAY_RULES,
        RoomKind::Office => OFFICE_RULES,
        RoomKind::Closet => CLOSET_RULES,
        RoomKind::LaundryRoom => LAUNDRY_ROOM_RULES,
        RoomKind::Entryway => ENTRYWAY_RULES,
        RoomKind::Gym => GYM_RULES,
        RoomKind::FamilyRoom => FAMILY_ROOM_RULES,
    }
}

/// Clearance the robot needs to pass between objects (0.3 m), in cells.
const WALK_CLEARANCE: u8 = 6;

/// Whether the room stays walkable: with the candidate objects in place, every door of the
/// room is reachable from every other through cells at least [`WALK_CLEARANCE`] from any
/// obstacle, and that region covers at least a third of the floor.
fn room_walkable(room: &Room, plan: &FloorPlan, blocks: &[Rect]) -> bool {
    let r = room.rect;
    let (h, w) = (r.height() as u32, r.width() as u32);
    let mut obstacle = GrayImage::from_pixel(w, h, Luma([0]));
    for (y, x) in Rect::new(0, 0, h as i32, w as i32).cells() {
        if y == 0 || x == 0 || y == h as i32 - 1 || x == w as i32 - 1 {
            obstacle.put_pixel(x as u32, y as u32, Luma([255]));
        }
    }
    let doors: Vec<&crate::layout::Door> = plan
        .doors
        .iter()
        .filter(|d| d.rooms.0 == room.id || d.rooms.1 == room.id)
        .collect();
    for d in &doors {
        for (y, x) in d.opening.cells() {
            if r.contains(y, x) {
                obstacle.put_pixel((x - r.c0) as u32, (y - r.r0) as u32, Luma([0]));
            }
        }
    }
    for b in blocks {
        for (y, x) in b.cells() {
            if r.contains(y, x) {
                obstacle.put_pixel((x - r.c0) as u32, (y - r.r0) as u32, Luma([255]));
            }
        }
    }
    let blocked = imageproc::morphology::dilate(&obstacle, Norm::LInf, WALK_CLEARANCE);
    let open = |y: i32, x: i32| {
        y >= 0
            && x >= 0
            && y < h as i32
            && x < w as i32
            && blocked.get_pixel(x as u32, y as u32).0[0] == 0
    };
    // A point just inside the room in front of each door.
    let seeds: Vec<(i32, i32)> = doors
        .iter()
        .map(|d| {
            let (cr, cc) = d.opening.center();
            let (mut y, mut x) = (cr as i32 - r.r0, cc as i32 - r.c0);
            let step = WALK_CLEARANCE as i32 + 2;
            if d.horizontal_wall {
                y = if y < h as i32 / 2 {
                    step
                } else {
                    h as i32 - 1 - step
                };
            } else {
                x = if x < w as i32 / 2 {
                    step
                } else {
                    w as i32 - 1 - step
                };
            }
            (y, x)
        })
        .collect();
    let Some(&first) = seeds.first() else {
        return false;
    };
    if !seeds.iter().all(|&(y, x)| open(y, x)) {
        return false;
    }
    let mut seen = vec![false; (w * h) as usize];
    let mut queue = VecDeque::from([first]);
    seen[(first.0 as u32 * w + first.1 as u32) as usize] = true;
    let mut count = 0usize;
    while let Some((y, x)) = queue.pop_front() {
        count += 1;
        for (dy, dx) in [(-1, 0), (1, 0), (0, -1), (0, 1)] {
            let (ny, nx) = (y + dy, x + dx);
            if open(ny, nx) && !seen[(ny as u32 * w + nx as u32) as usize] {
                seen[(ny as u32 * w + nx as u32) as usize] = true;
                queue.push_back((ny, nx));
            }
        }
    }
    let interior = room.interior().area() as usize;
    seeds
        .iter()
        .all(|&(y, x)| seen[(y as u32 * w + x as u32) as usize])
        && count * 3 >= interior
}

/// A candidate footprint for `place` in `room`, or `None` if it does not fit.
fn candidate(
    rng: &mut impl Rng,
    room: &Room,
    place: Place,
    long: i32,
    short: i32,
    parents: &[&Object],
) -> Option<Rect> {
    let inner = room.interior();
    let side = rng.random_range(0..4);
    // Sides 0/1 run along rows (top/bottom wall), 2/3 along columns (left/right wall).
    let (h, w) = if side < 2 {
        (short, long)
    } else {
        (long, short)
    };
    let span = |lo: i32, hi: i32, len: i32, rng: &mut dyn rand::RngCore| -> Option<i32> {
        (hi - lo >= len).then(|| rng.random_range(lo..=hi - len))
    };
    let against = |rng: &mut dyn rand::RngCore| -> Option<Rect> {
        Some(match side {
            0 => {
                let c = span(inner.c0, inner.c1, w, rng)?;
                Rect::new(inner.r0, c, inner.r0 + h, c + w)
            }
            1 => {
                let c = span(inner.c0, inner.c1, w, rng)?;
                Rect::new(inner.r1 - h, c, inner.r1, c + w)
            }
            2 => {
                let r = span(inner.r0, inner.r1, h, rng)?;
                Rect::new(r, inner.c0, r + h, inner.c0 + w)
            }
            _ => {
                let r = span(inner.r0, inner.r1, h, rng)?;
                Rect::new(r, inner.c1 - w, r + h, inner.c1)
            }
        })
    };
    match place {
        Wall => against(rng),
        Corner => {
            let (top, left) = (rng.random_bool(0.5), rng.random_bool(0.5));
            let r0 = if top { inner.r0 } else { inner.r1 - short };
            let c0 = if left { inner.c0 } else { inner.c1 - long };
            Some(Rect::new(r0, c0, r0 + short, c0 + long))
        }
        Center => {
            let m = px(0.8);
            let (h, w) = if rng.random_bool(0.5) {
                (short, long)
            } else {
                (long, short)
            };
            let r = span(inner.r0 + m, inner.r1 - m, h, rng)?;
            let c = span(inner.c0 + m, inner.c1 - m, w, rng)?;
            Some(Rect::new(r, c, r + h, c + w))
        }
        OnTop(_) => {
            let p = parents.get(rng.random_range(0..parents.len().max(1)))?.rect;
            let (h, w) = if p.width() >= p.height() {
                (short, long)
            } else {
                (long, short)
            };
            let (h, w) = (h.min(p.height() - 2), w.min(p.width() - 2));
            if h < 2 || w < 2 {
                return None;
            }
            let r = span(p.r0 + 1, p.r1 - 1, h, rng)?;
            let c = span(p.c0 + 1, p.c1 - 1, w, rng)?;
            Some(Rect::new(r, c, r + h, c + w))
        }
        Around(_) => {
            let p = parents.get(rng.random_range(0..parents.len().max(1)))?.rect;
            let gap = 2;
            let s = short;
            Some(match side {
                0 => {
                    let c = span(p.c0, p.c1, s, rng)?;
                    Rect::new(p.r0 - gap - s, c, p.r0 - gap, c + s)
                }
                1 => {
                    let c = span(p.c0, p.c1, s, rng)?;
                    Rect::new(p.r1 + gap, c, p.r1 + gap + s, c + s)
                }
                2 => {
                    let r = span(p.r0, p.r1, s, rng)?;
                    Rect::new(r, p.c0 - gap - s, r + s, p.c0 - gap)
                }
                _ => {
                    let r = span(p.r0, p.r1, s, rng)?;
                    Rect::new(r, p.c1 + gap, r + s, p.c1 + gap + s)
                }
            })
        }
    }
}

/// Furnishes every room of the plan.
pub fn furnish(rng: &mut impl Rng, plan: &FloorPlan) -> Vec<Object> {
    let mut objects: Vec<Object> = Vec::new();
    for room in &plan.rooms {
        let keep_out: Vec<Rect> = plan
            .doors
            .iter()
            .filter(|d| d.rooms.0 == room.id || d.rooms.1 == room.id)
            .map(|d| d.keep_out(px(0.9)))
            .collect();
        let first = objects.len();
        for &(cat, p, (lo, hi), (l0, l1), (s0, s1), place, height) in rules(room.kind) {
            if !rng.random_bool(p) {
                continue;
            }
            let count = rng.random_range(lo..=hi);
            for _ in 0..count {
                let parents: Vec<&Object> = match place {
                    OnTop(pc) | Around(pc) => objects[first..]
                        .iter()
                        .filter(|o| o.category == pc)
                        .collect(),
                    _ => Vec::new(),
                };
                if matches!(place, OnTop(_) | Around(_)) && parents.is_empty() {
                    break;
                }
                for _attempt in 0..25 {
                    let long = px(rng.random_range(l0..=l1));
                    let short = px(rng.random_range(s0..=s1)).min(long).max(2);
                    let Some(rect) = candidate(rng, room, place, long, short, &parents) else {
                        continue;
                    };
                    let on_top_of = match place {
                        OnTop(_) => parents
                            .iter()
                            .find(|o| rect.is_inside(&o.rect))
                            .map(|o| o.id),
                        _ => None,
                    };
                    if let OnTop(_) = place {
                        if on_top_of.is_none() {
                            continue;
                        }
                    } else {
                        let clash = !rect.is_inside(&room.interior())
                            || keep_out.iter().any(|k| k.intersects(&rect))
                            || objects[first..]
                                .iter()
                                .any(|o| o.on_top_of.is_none() && o.rect.grow(1).intersects(&rect));
                        if clash {
                            continue;
                        }
                        let mut blocks: Vec<Rect> = objects[first..]
                            .iter()
                            .filter(|o| o.on_top_of.is_none())
                            .map(|o| o.rect)
                            .collect();
                        blocks.push(rect);
                        if !room_walkable(room, plan, &blocks) {
                            continue;
                        }
                    }
                    objects.push(Object {
                        id: objects.len(),
                        category: cat,
                        rect,
                        room: room.id,
                        on_top_of,
                        height_m: height,
                        color: object_color(rng, cat),
                    });
                    break;
                }
            }
        }
    }
    objects
}
