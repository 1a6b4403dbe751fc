//! Scoring a mapped scene against the ground-truth map it should reproduce: free-space IoU,
//! semantic accuracy on the cells the map observed, and coverage of the true free area.
//! Cells are compared at the ground truth's cell centres, looked up in the mapped grid.

use crate::project::Projection;
use navone_runtime::map::OCC_FREE;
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
}

pub fn score(mapped: &Projection, truth: &TopDownMap) -> Score {
    let m = &mapped.map;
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
            let looked = m
                .contains(p)
                .then_some((p.row as u32, p.col as u32))
                .filter(|&(pr, pc)| mapped.observed[(pr * m.width() + pc) as usize]);
            let pred_free = looked.is_some_and(|(pr, pc)| m.occ.get_pixel(pc, pr).0[0] == OCC_FREE);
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
    }
}
