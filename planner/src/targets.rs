//! Dense maps made from a reference path and goal: what the oracle planner plans on and what
//! training supervises with. The path map is a Gaussian tube around the reference polyline
//! (value `exp(−d²/2σ²)` of the distance `d` from a cell centre to the polyline); the goal
//! map a Gaussian blob at the goal. A tube rather than a one-cell line, because the
//! reference is one of many equally good routes and a one-cell target punishes predictions a
//! cell off as hard as ones a room off; a blob rather than a single cell for the same reason
//! at the goal, whose argmax is still the goal cell.

use navone_runtime::GridTransform;

/// Distance from point `p` to segment `a–b` (all in cell units).
fn segment_distance(p: (f64, f64), a: (f64, f64), b: (f64, f64)) -> f64 {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let len2 = dx * dx + dy * dy;
    let t = if len2 > 0.0 {
        (((p.0 - a.0) * dx + (p.1 - a.1) * dy) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let (qx, qy) = (a.0 + t * dx, a.1 + t * dy);
    (p.0 - qx).hypot(p.1 - qy)
}

/// Gaussian tube of width σ (cells) around a world polyline of `[x, y, z]` points.
pub fn path_target(
    width: usize,
    height: usize,
    t: &GridTransform,
    path: &[[f64; 3]],
    sigma: f64,
) -> Vec<f32> {
    let mut out = vec![0f32; width * height];
    let pts: Vec<(f64, f64)> = path
        .iter()
        .map(|p| {
            let (r, c) = t.world_to_continuous(p[0], p[2]);
            (r, c)
        })
        .collect();
    let reach = (3.0 * sigma).ceil();
    let segments: Vec<((f64, f64), (f64, f64))> = match pts.len() {
        0 => Vec::new(),
        1 => vec![(pts[0], pts[0])],
        _ => pts.windows(2).map(|w| (w[0], w[1])).collect(),
    };
    for (a, b) in segments {
        let r0 = (a.0.min(b.0) - reach).floor().max(0.0) as usize;
        let r1 = ((a.0.max(b.0) + reach).ceil() as usize).min(height);
        let c0 = (a.1.min(b.1) - reach).floor().max(0.0) as usize;
        let c1 = ((a.1.max(b.1) + reach).ceil() as usize).min(width);
        for r in r0..r1 {
            for c in c0..c1 {
                let d = segment_distance((r as f64 + 0.5, c as f64 + 0.5), a, b);
                let v = (-(d * d) / (2.0 * sigma * sigma)).exp() as f32;
                let cell = &mut out[r * width + c];
                *cell = cell.max(v);
            }
        }
    }
    out
}

/// Gaussian blob of width σ (cells) at a world point; its maximum is the point's cell.
pub fn goal_target(
    width: usize,
    height: usize,
    t: &GridTransform,
    goal: [f64; 3],
    sigma: f64,
) -> Vec<f32> {
    path_target(width, height, t, &[goal], sigma)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tube_and_blob_peak_on_the_reference() {
        let t = GridTransform::new(0.0, 0.0, 0.1);
        let p = path_target(40, 30, &t, &[[0.55, 0.0, 1.05], [3.05, 0.0, 1.05]], 1.5);
        // Row 10 (Z 1.0–1.1) holds the line: 1 at cell centres on it, falling off across.
        assert!((p[10 * 40 + 20] - 1.0).abs() < 1e-6);
        assert!(p[12 * 40 + 20] < p[11 * 40 + 20] && p[11 * 40 + 20] < 1.0);
        assert_eq!(p[25 * 40 + 20], 0.0);
        let g = goal_target(40, 30, &t, [2.03, 0.0, 1.07], 2.0);
        let arg = g
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(b.1))
            .unwrap()
            .0;
        let cell = t.world_to_pixel(2.03, 1.07);
        assert_eq!((arg / 40, arg % 40), (cell.row as usize, cell.col as usize));
    }
}
