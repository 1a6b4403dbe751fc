//! Floor plans: a house rectangle cut into rooms (with a hallway in the larger houses), room
//! kinds, doors between adjacent rooms that connect every room, and windows in the outer
//! walls. Everything is in map pixels of 0.05 m.

use crate::rect::Rect;
use crate::rooms::RoomKind;
use rand::Rng;
use serde::{Deserialize, Serialize};

/// Metres per pixel of the generated maps.
pub const METERS_PER_PIXEL: f64 = 0.05;
/// Void border around the house, in pixels.
pub const MARGIN: i32 = 12;
/// Smallest room side (2.2 m).
const MIN_SIDE: i32 = 44;
/// Doors keep this far from wall junctions (0.3 m).
const DOOR_CORNER_GAP: i32 = 6;

pub fn px(m: f64) -> i32 {
    (m / METERS_PER_PIXEL).round() as i32
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Room {
    pub id: usize,
    pub kind: RoomKind,
    /// The room's tile of the house; its outer ring of cells is wall.
    pub rect: Rect,
}

impl Room {
    /// Cells inside the walls.
    pub fn interior(&self) -> Rect {
        self.rect.grow(-1)
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Door {
    pub rooms: (usize, usize),
    /// The wall cells cut open (two cells deep, 0.8–1.2 m wide).
    pub opening: Rect,
    /// True when the wall runs along a row (the door is crossed vertically in the image).
    pub horizontal_wall: bool,
}

impl Door {
    /// Cells to keep clear of furniture on both sides: the opening grown by `depth` across
    /// the wall and 3 cells along it.
    pub fn keep_out(&self, depth: i32) -> Rect {
        let o = self.opening;
        if self.horizontal_wall {
            Rect::new(o.r0 - depth, o.c0 - 3, o.r1 + depth, o.c1 + 3)
        } else {
            Rect::new(o.r0 - 3, o.c0 - depth, o.r1 + 3, o.c1 + depth)
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Window {
    pub rect: Rect,
    pub blinds: bool,
}

/// The plan of one house before furniture.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FloorPlan {
    /// Map size in pixels, margin included.
    pub width: i32,
    pub height: i32,
    /// The house rectangle inside the margin.
    pub house: Rect,
    pub rooms: Vec<Room>,
    pub doors: Vec<Door>,
    pub windows: Vec<Window>,
}

/// Cuts `rects` until there are `k`, splitting the largest splittable piece each time.
/// `allowed(rect, vertical_cut)` says which cuts a piece may take.
fn bsp(
    rng: &mut impl Rng,
    mut rects: Vec<Rect>,
    k: usize,
    allowed: impl Fn(&Rect, bool) -> bool,
) -> Vec<Rect> {
    while rects.len() < k {
        let can = |r: &Rect, vertical: bool| {
            let len = if vertical { r.width() } else { r.height() };
            len >= 2 * MIN_SIDE && allowed(r, vertical)
        };
        let Some((i, _)) = rects
            .iter()
            .enumerate()
            .filter(|(_, r)| can(r, true) || can(r, false))
            .max_by_key(|(_, r)| r.area())
        else {
            break;
        };
        let r = rects.swap_remove(i);
        let vertical = match (can(&r, true), can(&r, false)) {
            (true, true) => {
                let ratio = r.width() as f64 / r.height() as f64;
                if ratio > 1.3 {
                    true
                } else if ratio < 1.0 / 1.3 {
                    false
                } else {
                    rng.random_bool(0.5)
                }
            }
            (v, _) => v,
        };
        let len = if vertical { r.width() } else { r.height() };
        let cut =
            ((len as f64 * rng.random_range(0.35..0.65)) as i32).clamp(MIN_SIDE, len - MIN_SIDE);
        if vertical {
            rects.push(Rect::new(r.r0, r.c0, r.r1, r.c0 + cut));
            rects.push(Rect::new(r.r0, r.c0 + cut, r.r1, r.c1));
        } else {
            rects.push(Rect::new(r.r0, r.c0, r.r0 + cut, r.c1));
            rects.push(Rect::new(r.r0 + cut, r.c0, r.r1, r.c1));
        }
    }
    rects.sort_by_key(|r| (r.r0, r.c0));
    rects
}

fn transpose(r: Rect) -> Rect {
    Rect::new(r.c0, r.r0, r.c1, r.r1)
}

/// Assigns room kinds: the largest room is the living room, a kitchen, a bedroom and a
/// bathroom always exist, the rest follows room size.
fn assign_kinds(rng: &mut impl Rng, areas_m2: &[f64]) -> Vec<RoomKind> {
    let mut order: Vec<usize> = (0..areas_m2.len()).collect();
    order.sort_by(|&a, &b| areas_m2[b].total_cmp(&areas_m2[a]).then(a.cmp(&b)));
    let mut kinds = vec![None; areas_m2.len()];
    kinds[order[0]] = Some(RoomKind::LivingRoom);
    let smallest = *order.last().expect("at least four rooms");
    kinds[smallest] = Some(RoomKind::Bathroom);
    kinds[order[1]] = Some(RoomKind::Kitchen);
    kinds[order[2]] = Some(RoomKind::Bedroom);
    // Kinds of which a house has at most one; removed once used.
    let mut once = vec![
        RoomKind::DiningRoom,
        RoomKind::Entryway,
        RoomKind::Gym,
        RoomKind::FamilyRoom,
        RoomKind::LaundryRoom,
    ];
    for &i in &order {
        if kinds[i].is_some() {
            continue;
        }
        let a = areas_m2[i];
        let mut options: Vec<(RoomKind, u32)> = if a < 6.0 {
            vec![
                (RoomKind::Closet, 3),
                (RoomKind::Bathroom, 3),
                (RoomKind::LaundryRoom, 2),
            ]
        } else if a < 12.0 {
            vec![
                (RoomKind::Bedroom, 4),
                (RoomKind::Bathroom, 2),
                (RoomKind::Office, 2),
                (RoomKind::LaundryRoom, 1),
                (RoomKind::Entryway, 1),
                (RoomKind::Gym, 1),
            ]
        } else {
            vec![
                (RoomKind::Bedroom, 4),
                (RoomKind::DiningRoom, 2),
                (RoomKind::Office, 2),
                (RoomKind::FamilyRoom, 1),
                (RoomKind::Gym, 1),
            ]
        };
        // Some kinds appear at most once a house.
        let limited = [
            RoomKind::DiningRoom,
            RoomKind::Entryway,
            RoomKind::Gym,
            RoomKind::FamilyRoom,
            RoomKind::LaundryRoom,
        ];
        options.retain(|(k, _)| !limited.contains(k) || once.contains(k));
        let total: u32 = options.iter().map(|o| o.1).sum();
        let mut pick = rng.random_range(0..total);
        let kind = options
            .iter()
            .find(|(_, w)| {
                if pick < *w {
                    true
                } else {
                    pick -= w;
                    false
                }
            })
            .map(|o| o.0)
            .unwrap_or(RoomKind::Bedroom);
        once.retain(|k| *k != kind);
        kinds[i] = Some(kind);
    }
    kinds
        .into_iter()
        .map(|k| k.unwrap_or(RoomKind::Bedroom))
        .collect()
}

/// A shared wall between two room tiles long enough for a door: `(horizontal_wall, line,
/// lo, hi)` where `line` is the boundary row/column and `[lo, hi)` the shared span.
fn shared_wall(a: &Rect, b: &Rect) -> Option<(bool, i32, i32, i32)> {
    let span = |lo: i32, hi: i32| (hi - lo >= px(0.8) + 2 * DOOR_CORNER_GAP).then_some((lo, hi));
    if a.r1 == b.r0 || b.r1 == a.r0 {
        let line = if a.r1 == b.r0 { a.r1 } else { a.r0 };
        span(a.c0.max(b.c0), a.c1.min(b.c1)).map(|(lo, hi)| (true, line, lo, hi))
    } else if a.c1 == b.c0 || b.c1 == a.c0 {
        let line = if a.c1 == b.c0 { a.c1 } else { a.c0 };
        span(a.r0.max(b.r0), a.r1.min(b.r1)).map(|(lo, hi)| (false, line, lo, hi))
    } else {
        None
    }
}

fn find(parent: &mut [usize], i: usize) -> usize {
    let mut r = i;
    while parent[r] != r {
        r = parent[r];
    }
    parent[i] = r;
    r
}

/// Draws a floor plan with `n_rooms` rooms (4..=12, the hallway counted). `None` when the
/// cut could not connect every room; the caller draws again.
pub fn generate_plan(rng: &mut impl Rng, n_rooms: usize) -> Option<FloorPlan> {
    let (short, long, tiles) = cut_tiles(rng, n_rooms)?;
    let flip = rng.random_bool(0.5);
    let place = |r: Rect| {
        let r = if flip { transpose(r) } else { r };
        Rect::new(r.r0 + MARGIN, r.c0 + MARGIN, r.r1 + MARGIN, r.c1 + MARGIN)
    };
    let house = place(Rect::new(0, 0, short, long));
    let rooms = name_rooms(rng, &tiles, place);
    let doors = place_doors(rng, &rooms)?;
    let windows = place_windows(rng, &rooms, &house);
    Some(FloorPlan {
        width: house.c1 + MARGIN,
        height: house.r1 + MARGIN,
        house,
        rooms,
        doors,
        windows,
    })
}

/// Rectangles of a cut house, each marked whether it is the hallway.
type Tiles = Vec<(Rect, bool)>;

/// The house's size (short and long side, pixels) and its tiles in the canonical frame (the
/// long axis along columns), each marked whether it is the hallway. From 7 rooms (half the
/// time at 6) a hallway runs along the long axis and the rooms on either side open onto it.
fn cut_tiles(rng: &mut impl Rng, n_rooms: usize) -> Option<(i32, i32, Tiles)> {
    let hallway = n_rooms >= 7 || (n_rooms == 6 && rng.random_bool(0.5));
    let area = n_rooms as f64 * rng.random_range(12.0..19.0);
    let aspect: f64 = rng.random_range(1.0..1.7);
    let long_m = (area * aspect).sqrt().clamp(8.0, 30.0);
    let short_m = (area / long_m).clamp(8.0, 30.0);
    let (long, short) = (px(long_m), px(short_m));
    let mut tiles: Tiles = Vec::new();
    if hallway {
        let hw = px(rng.random_range(1.2..1.6));
        let hr = ((short as f64 * rng.random_range(0.4..0.6)) as i32 - hw / 2)
            .clamp(MIN_SIDE + 6, short - hw - MIN_SIDE - 6);
        let top = Rect::new(0, 0, hr, long);
        let bottom = Rect::new(hr + hw, 0, short, long);
        let rest = n_rooms - 1;
        let k_top =
            ((rest as f64 * top.area() as f64 / (top.area() + bottom.area()) as f64).round()
                as usize)
                .clamp(1, rest - 1);
        for (band, k) in [(top, k_top), (bottom, rest - k_top)] {
            // Cut across the band first so that rooms open onto the hallway; a band too
            // short for its rooms also takes cuts along it (rooms behind rooms).
            let mut pieces = bsp(rng, vec![band], k, |_, vertical| vertical);
            if pieces.len() < k {
                pieces = bsp(rng, pieces, k, |_, _| true);
            }
            tiles.extend(pieces.into_iter().map(|r| (r, false)));
        }
        tiles.push((Rect::new(hr, 0, hr + hw, long), true));
    } else {
        let pieces = bsp(rng, vec![Rect::new(0, 0, short, long)], n_rooms, |_, _| {
            true
        });
        tiles.extend(pieces.into_iter().map(|r| (r, false)));
    }
    (tiles.len() >= 4).then_some((short, long, tiles))
}

/// The rooms of the tiles, placed in the house: kinds drawn for the ordinary tiles by their
/// areas, ids in reading order.
fn name_rooms(
    rng: &mut impl Rng,
    tiles: &[(Rect, bool)],
    place: impl Fn(Rect) -> Rect,
) -> Vec<Room> {
    let others: Vec<usize> = (0..tiles.len()).filter(|&i| !tiles[i].1).collect();
    let areas: Vec<f64> = others
        .iter()
        .map(|&i| tiles[i].0.area() as f64 * METERS_PER_PIXEL * METERS_PER_PIXEL)
        .collect();
    let kinds = assign_kinds(rng, &areas);
    let mut rooms: Vec<Room> = others
        .iter()
        .zip(kinds)
        .map(|(&i, kind)| (tiles[i].0, kind))
        .chain(
            tiles
                .iter()
                .filter(|t| t.1)
                .map(|t| (t.0, RoomKind::Hallway)),
        )
        .enumerate()
        .map(|(id, (r, kind))| Room {
            id,
            kind,
            rect: place(r),
        })
        .collect();
    rooms.sort_by_key(|r| (r.rect.r0, r.rect.c0));
    for (i, r) in rooms.iter_mut().enumerate() {
        r.id = i;
    }
    rooms
}

/// Bathrooms, closets and laundry rooms open onto one room only.
fn private(k: RoomKind) -> bool {
    matches!(
        k,
        RoomKind::Bathroom | RoomKind::Closet | RoomKind::LaundryRoom
    )
}

/// Doors: every hallway wall first (rooms open onto it), then a random spanning tree with
/// the living room as the hub, then a few loops between ordinary rooms. `None` when some
/// room stays unconnected.
fn place_doors(rng: &mut impl Rng, rooms: &[Room]) -> Option<Vec<Door>> {
    let n = rooms.len();
    let mut candidates = Vec::new();
    for a in 0..n {
        for b in a + 1..n {
            if let Some(w) = shared_wall(&rooms[a].rect, &rooms[b].rect) {
                let rank = |k: RoomKind| match k {
                    RoomKind::Hallway => 0,
                    RoomKind::LivingRoom | RoomKind::Entryway => 1,
                    _ => 2,
                };
                let prio = rank(rooms[a].kind).min(rank(rooms[b].kind));
                candidates.push((prio, rng.random::<u32>(), a, b, w));
            }
        }
    }
    candidates.sort_by_key(|c| (c.0, c.1));
    let mut parent: Vec<usize> = (0..n).collect();
    let mut doors = Vec::new();
    for &(prio, _, a, b, (horizontal, line, lo, hi)) in &candidates {
        let (ra, rb) = (find(&mut parent, a), find(&mut parent, b));
        let ordinary = !private(rooms[a].kind) && !private(rooms[b].kind);
        let hall = prio == 0 && !(private(rooms[a].kind) && private(rooms[b].kind));
        let spanning = ra != rb;
        let extra = !spanning && ordinary && rng.random_bool(0.25);
        let hall_extra = hall && !spanning && ordinary;
        if !(spanning || extra || hall_extra) {
            continue;
        }
        parent[ra] = rb;
        let dw = px(rng.random_range(0.8..1.2)).min(hi - lo - 2 * DOOR_CORNER_GAP);
        let start = rng.random_range(lo + DOOR_CORNER_GAP..=hi - DOOR_CORNER_GAP - dw);
        let opening = if horizontal {
            Rect::new(line - 1, start, line + 1, start + dw)
        } else {
            Rect::new(start, line - 1, start + dw, line + 1)
        };
        doors.push(Door {
            rooms: (a, b),
            opening,
            horizontal_wall: horizontal,
        });
    }
    let root = find(&mut parent, 0);
    (0..n)
        .all(|i| find(&mut parent, i) == root)
        .then_some(doors)
}

/// Windows in outer walls, away from corners.
fn place_windows(rng: &mut impl Rng, rooms: &[Room], house: &Rect) -> Vec<Window> {
    let mut windows = Vec::new();
    for room in rooms {
        let r = room.rect;
        let sides = [
            (r.r0 == house.r0, true, r.r0, r.c0, r.c1),
            (r.r1 == house.r1, true, r.r1, r.c0, r.c1),
            (r.c0 == house.c0, false, r.c0, r.r0, r.r1),
            (r.c1 == house.c1, false, r.c1, r.r0, r.r1),
        ];
        for (outer, horizontal, line, lo, hi) in sides {
            if !outer || room.kind == RoomKind::Closet || !rng.random_bool(0.6) {
                continue;
            }
            let len = hi - lo;
            let w = px(rng.random_range(0.8..2.0)).min(len - 2 * px(0.4));
            if w < px(0.6) {
                continue;
            }
            let start = lo + (len - w) / 2;
            let rect = if horizontal {
                Rect::new(line - 1, start, line + 1, start + w)
            } else {
                Rect::new(start, line - 1, start + w, line + 1)
            };
            windows.push(Window {
                rect,
                blinds: rng.random_bool(0.3),
            });
        }
    }
    windows
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn plans_tile_the_house_and_connect_every_room() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut made = 0;
        for i in 0..60 {
            let n = 4 + i % 9;
            let Some(plan) = generate_plan(&mut rng, n) else {
                continue;
            };
            made += 1;
            let total: i64 = plan.rooms.iter().map(|r| r.rect.area()).sum();
            assert_eq!(total, plan.house.area(), "rooms tile the house");
            let ext_m = |p: i32| p as f64 * METERS_PER_PIXEL;
            assert!((7.9..=30.1).contains(&ext_m(plan.house.width())));
            assert!((7.9..=30.1).contains(&ext_m(plan.house.height())));
            assert!(plan.rooms.len() >= 4 && plan.rooms.len() <= 12);
            for d in &plan.doors {
                let w = if d.horizontal_wall {
                    d.opening.width()
                } else {
                    d.opening.height()
                };
                assert!((16..=24).contains(&w), "door width {w} px");
            }
            if n >= 7 {
                assert!(plan.rooms.iter().any(|r| r.kind == RoomKind::Hallway));
            }
        }
        assert!(made >= 50, "only {made} of 60 plans connected");
    }
}
