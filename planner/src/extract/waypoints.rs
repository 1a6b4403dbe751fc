//! Thinning a cell path into line-of-sight waypoints that keep the path's clearance.

use super::Cell;
use navone_runtime::raster::segment;

/// Whether the straight segment between two cells runs over free cells only.
pub fn line_of_sight(a: Cell, b: Cell, occ: &[u8], width: usize) -> bool {
    segment_all(a, b, |i| occ[i] != 0, width)
}

/// Whether `ok` holds for every cell (by row-major index) of the straight segment between
/// two cells.
pub(super) fn segment_all(a: Cell, b: Cell, ok: impl Fn(usize) -> bool, width: usize) -> bool {
    segment((a.0 as i64, a.1 as i64), (b.0 as i64, b.1 as i64))
        .all(|(r, c)| ok(r as usize * width + c as usize))
}

/// The clearance (cells) a shortcut must keep is capped here: beyond it, a robot of any
/// sensible size passes, and demanding more would keep needless waypoints in open rooms.
pub const SHORTCUT_CLEARANCE_CAP: f32 = 8.0;

/// Thins a cell path into waypoints: from each kept cell, a far later cell reachable by a
/// straight shortcut over free cells that keeps at least the clearance of the path it
/// replaces (capped at [`SHORTCUT_CLEARANCE_CAP`]), so that a shortcut never grazes a door
/// jamb the search itself kept away from. Segments through obstacle cells keep every cell.
///
/// The shortcut's end is found by galloping (1, 2, 4, … cells ahead while the shortcut holds)
/// and then bisecting between the last shortcut that held and the first that did not: about
/// 2·log₂ L segment checks per waypoint rather than one per cell of the run, which on a long
/// straight corridor was quadratic in its length.
pub fn simplify_into(
    path: &[Cell],
    occ: &[u8],
    clearance: &[f32],
    width: usize,
    out: &mut Vec<Cell>,
) {
    out.clear();
    let Some(&first) = path.first() else { return };
    out.push(first);
    let at = |c: Cell| c.0 as usize * width + c.1 as usize;
    // Whether the shortcut path[i] → path[j] keeps the least clearance of path[i..=j].
    let holds = |i: usize, j: usize| {
        let need = path[i..=j]
            .iter()
            .map(|&c| clearance[at(c)])
            .fold(SHORTCUT_CLEARANCE_CAP, f32::min);
        segment_all(
            path[i],
            path[j],
            |k| occ[k] != 0 && clearance[k] >= need,
            width,
        )
    };
    let last = path.len() - 1;
    let mut i = 0;
    while i < last {
        // path[i + 1] is always reachable (a step of the search); `bad` is the first end
        // known not to hold, past the path until one fails. Gallop until then, then bisect.
        let (mut good, mut bad, mut step) = (i + 1, last + 1, 1);
        while good + 1 < bad {
            let next = if bad > last {
                (good + step).min(last)
            } else {
                good + (bad - good) / 2
            };
            if holds(i, next) {
                good = next;
                step *= 2;
            } else {
                bad = next;
            }
        }
        out.push(path[good]);
        i = good;
    }
}
