//! Scoring a mapped scene (the mapper's, offline or live) against the ground-truth map it
//! should reproduce: free-space IoU, semantic accuracy on the cells the map observed,
//! coverage of the true free area, and the map's registration (the shift that would fit it
//! best: a map 10 cm off still has a free IoU above 0.9, so IoU alone does not catch it).
//! Cells are compared at the ground truth's cell centres, looked up in the mapped grid; an
//! image of where they disagree, and how much of each kind, shows what to look at.

use navone_runtime::map::{footprint_fits, OCC_FREE};
use navone_runtime::raster::disc;
use navone_runtime::{Pixel, TopDownMap};
use serde::Serialize;

#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Score {
    /// |mapped free ∩ true free| / |mapped free ∪ true free|.
    pub free_iou: f64,
    /// Share of observed cells whose class is the true one.
    pub semantic_accuracy: f64,
    /// Share of the true free cells the map observed.
    pub coverage: f64,
    /// The shift (rows, columns of the truth's cells, each within ±[`MAX_SHIFT`]) by which
    /// the map lies off the truth: where its free IoU is highest ((0, 0) for a map in
    /// register; the smaller shift wins a tie).
    pub alignment_cells: [i64; 2],
}

/// The largest shift [`Score::alignment_cells`] looks for, cells.
pub const MAX_SHIFT: i64 = 3;

/// Free IoU over the truth's cells of the map looked up `shift` truth cells away.
fn free_iou_shifted(m: &TopDownMap, truth: &TopDownMap, [dr, dc]: [i64; 2]) -> f64 {
    let (mt, tt) = (m.transform(), truth.transform());
    let s = truth.meta.meters_per_pixel;
    let (mut inter, mut union) = (0usize, 0usize);
    for r in 0..truth.height() as i64 {
        for c in 0..truth.width() as i64 {
            let w = tt.pixel_center_to_world(Pixel::new(r, c));
            let gt_free = truth.is_free(Pixel::new(r, c));
            let pred_free = m.is_free(mt.world_to_pixel(w.x + dc as f64 * s, w.y + dr as f64 * s));
            inter += (gt_free && pred_free) as usize;
            union += (gt_free || pred_free) as usize;
        }
    }
    inter as f64 / union.max(1) as f64
}

/// [`Score::alignment_cells`].
pub fn alignment(m: &TopDownMap, truth: &TopDownMap) -> [i64; 2] {
    let shifts =
        (-MAX_SHIFT..=MAX_SHIFT).flat_map(|r| (-MAX_SHIFT..=MAX_SHIFT).map(move |c| [r, c]));
    let mut best = ([0, 0], f64::NEG_INFINITY);
    for shift in shifts {
        let iou = free_iou_shifted(m, truth, shift);
        let size = |[r, c]: [i64; 2]| r.abs().max(c.abs());
        if iou > best.1 || (iou == best.1 && size(shift) < size(best.0)) {
            best = (shift, iou);
        }
    }
    best.0
}

pub fn score(m: &TopDownMap, truth: &TopDownMap) -> Score {
    let mt = m.transform();
    let tt = truth.transform();
    let (mut inter, mut union) = (0usize, 0usize);
    let (mut observed, mut correct) = (0usize, 0usize);
    let (mut true_free, mut seen_free) = (0usize, 0usize);
    for r in 0..truth.height() {
        for c in 0..truth.width() {
            let w = tt.pixel_center_to_world(Pixel::new(r as i64, c as i64));
            let p = mt.world_to_pixel(w.x, w.y);
            let gt_free = truth.occ.get_pixel(c, r).0[0] == OCC_FREE;
            let looked = m.is_observed(p).then_some((p.row as u32, p.col as u32));
            let pred_free = m.is_free(p);
            inter += (gt_free && pred_free) as usize;
            union += (gt_free || pred_free) as usize;
            true_free += gt_free as usize;
            if let Some((pr, pc)) = looked {
                observed += 1;
                correct += (m.sem.get_pixel(pc, pr) == truth.sem.get_pixel(c, r)) as usize;
                seen_free += gt_free as usize;
            }
        }
    }
    // Mapped free cells outside the true map's extent are false positives too.
    for r in 0..m.height() {
        for c in 0..m.width() {
            if m.occ.get_pixel(c, r).0[0] != OCC_FREE {
                continue;
            }
            let w = mt.pixel_center_to_world(Pixel::new(r as i64, c as i64));
            if !truth.contains(tt.world_to_pixel(w.x, w.y)) {
                union += 1;
            }
        }
    }
    let ratio = |a: usize, b: usize| if b == 0 { 0.0 } else { a as f64 / b as f64 };
    Score {
        free_iou: ratio(inter, union),
        semantic_accuracy: ratio(correct, observed),
        coverage: ratio(seen_free, true_free),
        alignment_cells: alignment(m, truth),
    }
}

/// The true free cells (row-major) a round robot of `radius_m` that starts at world
/// `(x, z)` can get to: the floor under every footprint whose centre it can drive to
/// (centres clear of every obstacle by the radius, joined 8-connected). What an explorer is
/// asked to cover; free space sealed off or behind a gap too narrow for it is not.
pub fn reachable_free(truth: &TopDownMap, (x, z): (f64, f64), radius_m: f64) -> Vec<bool> {
    let (w, h) = (truth.width() as usize, truth.height() as usize);
    let t = truth.transform();
    let radius = radius_m / t.meters_per_pixel;
    let centres = footprint_fits(truth, radius);
    let free = |i: usize| truth.occ.as_raw()[i] == OCC_FREE;
    let mut reached = vec![false; w * h];
    let mut area = vec![false; w * h];
    let s = t.world_to_pixel(x, z);
    if !truth.contains(s) {
        return area;
    }
    let start = s.row as usize * w + s.col as usize;
    let mut queue = std::collections::VecDeque::from([start]);
    reached[start] = true;
    while let Some(i) = queue.pop_front() {
        let (r, c) = ((i / w) as i64, (i % w) as i64);
        disc((w, h), (r, c), radius, |j| area[j] = free(j));
        for (dr, dc) in (-1..=1).flat_map(|a| (-1..=1).map(move |b| (a, b))) {
            let (rr, cc) = (r + dr, c + dc);
            if rr < 0 || cc < 0 || rr >= h as i64 || cc >= w as i64 {
                continue;
            }
            let j = rr as usize * w + cc as usize;
            if !reached[j] && centres[j] && free(j) {
                reached[j] = true;
                queue.push_back(j);
            }
        }
    }
    area
}

/// The share of `area` (cells of `truth`, row-major) that the map `m` observed.
pub fn coverage_of(m: &TopDownMap, truth: &TopDownMap, area: &[bool]) -> f64 {
    let (mt, tt) = (m.transform(), truth.transform());
    let w = truth.width() as usize;
    let (mut inside, mut seen) = (0usize, 0usize);
    for (i, _) in area.iter().enumerate().filter(|(_, &a)| a) {
        let p = tt.pixel_center_to_world(Pixel::new((i / w) as i64, (i % w) as i64));
        inside += 1;
        seen += m.is_observed(mt.world_to_pixel(p.x, p.y)) as usize;
    }
    if inside == 0 {
        0.0
    } else {
        seen as f64 / inside as f64
    }
}

/// Where a map disagrees with the truth, on the truth's grid ([`disagreement`]).
#[derive(Debug, Clone)]
pub struct Disagreement {
    /// Per true cell: [`AGREE_FREE`], [`FREE_UNSEEN`], [`FREE_AS_OBSTACLE`],
    /// [`OBSTACLE_AS_FREE`] or [`AGREE_NOT_FREE`].
    pub image: image::RgbImage,
    pub areas: MistakeAreas,
}

/// The area of each kind of mistake a map makes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MistakeAreas {
    /// True free floor the map has not observed, m².
    pub free_unseen_m2: f64,
    /// True free floor the map marks an obstacle, m² (what stops a robot that could pass).
    pub free_as_obstacle_m2: f64,
    /// Cells not free in truth (obstacles, the inside of things) that the map marks free, m².
    pub obstacle_as_free_m2: f64,
}

/// True free, mapped free: light grey.
pub const AGREE_FREE: [u8; 3] = [200, 200, 200];
/// True free, not observed: red.
pub const FREE_UNSEEN: [u8; 3] = [230, 0, 0];
/// True free, mapped an obstacle: blue.
pub const FREE_AS_OBSTACLE: [u8; 3] = [0, 60, 255];
/// Not free in truth, mapped free: orange.
pub const OBSTACLE_AS_FREE: [u8; 3] = [255, 160, 0];
/// Not free in truth nor in the map: black.
pub const AGREE_NOT_FREE: [u8; 3] = [0, 0, 0];

/// [`Disagreement`] of the map `m` with `truth`, each true cell looked up in `m` at its
/// centre, as [`score`] does.
pub fn disagreement(m: &TopDownMap, truth: &TopDownMap) -> Disagreement {
    use navone_runtime::occupancy::Occupancy;
    let (mt, tt) = (m.transform(), truth.transform());
    let cell = truth.meta.meters_per_pixel.powi(2);
    let mut areas = MistakeAreas {
        free_unseen_m2: 0.0,
        free_as_obstacle_m2: 0.0,
        obstacle_as_free_m2: 0.0,
    };
    let image = image::RgbImage::from_fn(truth.width(), truth.height(), |c, r| {
        let w = tt.pixel_center_to_world(Pixel::new(r as i64, c as i64));
        let mapped = m.occupancy_at(mt.world_to_pixel(w.x, w.y));
        let (colour, area) = match (truth.occ.get_pixel(c, r).0[0] == OCC_FREE, mapped) {
            (true, Some(Occupancy::Free)) => (AGREE_FREE, None),
            (true, Some(Occupancy::Obstacle)) => {
                (FREE_AS_OBSTACLE, Some(&mut areas.free_as_obstacle_m2))
            }
            (true, _) => (FREE_UNSEEN, Some(&mut areas.free_unseen_m2)),
            (false, Some(Occupancy::Free)) => {
                (OBSTACLE_AS_FREE, Some(&mut areas.obstacle_as_free_m2))
            }
            (false, _) => (AGREE_NOT_FREE, None),
        };
        if let Some(a) = area {
            *a += cell;
        }
        image::Rgb(colour)
    });
    Disagreement { image, areas }
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::{GrayImage, Luma, RgbImage};
    use navone_runtime::map::{OCC_FREE, OCC_OBSTACLE};
    use navone_runtime::{MapMeta, FLOOR, WALL};

    /// A 3 × 3 m room of 5 cm cells: walls round it, a wall stub and a pillar inside.
    fn room() -> TopDownMap {
        let wall = |x: u32, y: u32| {
            x < 2
                || y < 2
                || x >= 58
                || y >= 58
                || (x == 30 && y < 25)
                || (40..44).contains(&x) && (40..44).contains(&y)
        };
        let sem = GrayImage::from_fn(60, 60, |x, y| Luma([if wall(x, y) { WALL } else { FLOOR }]));
        let occ = GrayImage::from_fn(60, 60, |x, y| {
            Luma([if wall(x, y) { OCC_OBSTACLE } else { OCC_FREE }])
        });
        let meta = MapMeta {
            meters_per_pixel: 0.05,
            origin_x: 1.0,
            origin_z: -2.0,
            width: 60,
            height: 60,
            floor_y: 0.0,
        };
        TopDownMap::new(meta, RgbImage::new(60, 60), sem, occ).unwrap()
    }

    #[test]
    fn a_map_ten_centimetres_off_keeps_a_high_iou_but_not_its_registration() {
        let truth = room();
        let exact = score(&truth, &truth);
        assert_eq!(exact.free_iou, 1.0);
        assert_eq!(exact.alignment_cells, [0, 0]);
        let mut off = truth.clone();
        off.meta.origin_x += 0.10;
        off.meta.origin_z -= 0.05;
        let s = score(&off, &truth);
        assert!(s.free_iou > 0.85, "IoU {} alone would pass it", s.free_iou);
        assert_eq!(s.alignment_cells, [-1, 2]);
    }

    #[test]
    fn the_disagreement_image_names_each_kind_of_mistake_where_it_is() {
        let truth = room();
        let mut m = truth.clone();
        // A free cell left unseen, one marked an obstacle, a wall cell marked free.
        m.occ
            .put_pixel(10, 10, Luma([navone_runtime::map::OCC_UNKNOWN]));
        m.occ.put_pixel(20, 10, Luma([OCC_OBSTACLE]));
        m.occ.put_pixel(0, 10, Luma([OCC_FREE]));
        let d = disagreement(&m, &truth);
        let at = |x, y| d.image.get_pixel(x, y).0;
        assert_eq!(at(10, 10), FREE_UNSEEN);
        assert_eq!(at(20, 10), FREE_AS_OBSTACLE);
        assert_eq!(at(0, 10), OBSTACLE_AS_FREE);
        assert_eq!((at(11, 10), at(1, 10)), (AGREE_FREE, AGREE_NOT_FREE));
        let cell = 0.05 * 0.05;
        let a = d.areas;
        for area in [
            a.free_unseen_m2,
            a.free_as_obstacle_m2,
            a.obstacle_as_free_m2,
        ] {
            assert!((area - cell).abs() < 1e-12, "{area} m², one cell each");
        }
        let same = disagreement(&truth, &truth).areas;
        let total = same.free_unseen_m2 + same.free_as_obstacle_m2 + same.obstacle_as_free_m2;
        assert_eq!(total, 0.0);
    }

    /// Two 1.4 m rooms side by side, the wall between them open at rows 28..28 + `gap`.
    fn two_rooms(gap: u32) -> TopDownMap {
        let mut m = room();
        for y in 2..58 {
            let open = (28..28 + gap).contains(&y);
            m.occ
                .put_pixel(30, y, Luma([if open { OCC_FREE } else { OCC_OBSTACLE }]));
        }
        m
    }

    #[test]
    fn the_reachable_area_ends_at_a_gap_too_narrow_for_the_robot() {
        // Start in the left room (x = 1.0 + 0.5 m); a robot of radius 0.18 m needs 0.36 m.
        let start = (1.5, -0.5);
        let count = |area: &[bool], cols: std::ops::Range<usize>| {
            area.iter()
                .enumerate()
                .filter(|(i, &a)| a && cols.contains(&(i % 60)))
                .count()
        };
        let area = reachable_free(&two_rooms(6), start, 0.18);
        // The footprint reaches into the gap, not beyond it; of the left room's floor
        // (28 × 56 cells) all but the corners it cannot fit into.
        assert_eq!(count(&area, 32..60), 0, "the right room is out of reach");
        let left = count(&area, 0..30);
        assert!(
            (28 * 56 - 40..28 * 56).contains(&left),
            "{left} cells of the left room"
        );
        let wide = two_rooms(10);
        let area = reachable_free(&wide, start, 0.18);
        let right = count(&area, 31..60);
        assert!(right > 27 * 56 - 40 - 16, "{right} cells of the right room");
        // A map that saw only the left room covers about half of it.
        let mut seen = wide.clone();
        for y in 0..60 {
            for x in 31..60 {
                seen.occ
                    .put_pixel(x, y, Luma([navone_runtime::map::OCC_UNKNOWN]));
            }
        }
        let c = coverage_of(&seen, &wide, &area);
        assert!((0.45..0.55).contains(&c), "coverage {c}");
        assert_eq!(coverage_of(&wide, &wide, &area), 1.0);
    }
}
