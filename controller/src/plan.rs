//! The plan as the controller follows it: a ground-plane polyline with cumulative arc
//! lengths, projection of the robot onto it (searched only just ahead of the progress made,
//! so that a plan that passes a place twice is not short-cut) and the look-ahead point; and
//! the same plan bent clear of obstacles where it runs closer than the robot should.

/// Most samples along a plan kept clear (plus its waypoints): a plan whose waypoints lie
/// far apart (finite, so valid, but kilometres off) is sampled more coarsely rather than
/// into an unbounded path on the node's event loop.
pub const MAX_CLEAR_SAMPLES: usize = 4096;

/// [`PlanPath::locate`] bounds the distance first by every this many points of its window.
const SEED_STRIDE: usize = 4;

/// A polyline of `(x, z)` points.
#[derive(Debug, Clone, Default)]
pub struct PlanPath {
    pub points: Vec<[f64; 2]>,
    /// Arc length at each point.
    pub arc: Vec<f64>,
    /// The waypoints as the planner sent them.
    sent: Vec<[f64; 2]>,
}

fn project(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> (f64, [f64; 2]) {
    let (dx, dz) = (b[0] - a[0], b[1] - a[1]);
    let len2 = dx * dx + dz * dz;
    let t = if len2 > 0.0 {
        (((p[0] - a[0]) * dx + (p[1] - a[1]) * dz) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (t, [a[0] + t * dx, a[1] + t * dz])
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

impl PlanPath {
    /// Replaces the points (`[x, y, z]` world waypoints), reusing the buffers.
    pub fn set(&mut self, waypoints: &[[f64; 3]]) {
        self.sent.clear();
        self.sent.extend(waypoints.iter().map(|w| [w[0], w[2]]));
        self.points.clear();
        self.arc.clear();
        for i in 0..self.sent.len() {
            self.push(self.sent[i]);
        }
    }

    /// The plan as sent, sampled every `spacing` metres along each leg, with every sample
    /// but the goal moved by `clear` (the obstacle field's push out of the robot's
    /// inflation band): a planner's path may cut round a door frame closer than the
    /// controller's footprint, and followed as it is, every arc along it then looks like a
    /// collision and the robot stands before the door. The start moves with the rest: where
    /// the robot stands inside the band, a start kept where it is turned the first leg off
    /// the robot's way (50° at a cupboard's corner), every arc forward ended off that leg,
    /// and the robot stood. A plan longer than [`MAX_CLEAR_SAMPLES`] spacings is sampled
    /// more coarsely.
    pub fn keep_clear(&mut self, spacing: f64, clear: impl Fn([f64; 2]) -> [f64; 2]) {
        self.points.clear();
        self.arc.clear();
        let Some(&first) = self.sent.first() else {
            return;
        };
        let length: f64 = self.sent.windows(2).map(|w| dist(w[0], w[1])).sum();
        let spacing = spacing.max(length / MAX_CLEAR_SAMPLES as f64);
        self.push(clear(first));
        let last = self.sent.len() - 1;
        for i in 0..last {
            let (a, b) = (self.sent[i], self.sent[i + 1]);
            let k = (dist(a, b) / spacing).ceil().max(1.0) as usize;
            for j in 1..k {
                let t = j as f64 / k as f64;
                self.push(clear([a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])]));
            }
            self.push(if i + 1 == last { b } else { clear(b) });
        }
    }

    /// Appends a point unless it repeats the last.
    fn push(&mut self, p: [f64; 2]) {
        if let Some(&last) = self.points.last() {
            if dist(last, p) < 1e-9 {
                return;
            }
            let s = self.arc.last().copied().unwrap_or(0.0) + dist(last, p);
            self.arc.push(s);
        } else {
            self.arc.push(0.0);
        }
        self.points.push(p);
    }

    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    pub fn length(&self) -> f64 {
        self.arc.last().copied().unwrap_or(0.0)
    }

    pub fn goal(&self) -> [f64; 2] {
        self.points.last().copied().unwrap_or([0.0; 2])
    }

    /// Index of the segment that contains arc length `s`.
    fn segment_at(&self, s: f64) -> usize {
        let n = self.points.len();
        if n < 2 {
            return 0;
        }
        self.arc
            .partition_point(|&a| a <= s)
            .saturating_sub(1)
            .min(n - 2)
    }

    /// Projects `p` onto the plan between arc lengths `from` and `from + window`: the arc
    /// length of the projection and the distance to it (the first segment's, of equally
    /// near ones).
    ///
    /// The DWA locates two points of every arc it samples, on a plan kept clear at the map's
    /// cell size (some 40 segments in the window), so this skips what cannot be nearer: a
    /// segment ending `a` along the plan after a point `d` from `p` comes no nearer than
    /// `d - a`. The window's every [`SEED_STRIDE`]th point gives a first bound. Distances are
    /// compared squared, with one square root per point looked at (`hypot` in this loop
    /// took a third of the control step).
    pub fn locate(&self, p: [f64; 2], from: f64, window: f64) -> (f64, f64) {
        match self.points.len() {
            0 => return (0.0, f64::INFINITY),
            1 => return (0.0, dist(p, self.points[0])),
            _ => {}
        }
        let (i0, i1) = (self.segment_at(from), self.segment_at(from + window));
        let d2 = |q: [f64; 2]| (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2);
        let seed = (i0..=i1 + 1).step_by(SEED_STRIDE).chain([i1 + 1]);
        let mut bound = seed
            .map(|i| d2(self.points[i]))
            .fold(f64::INFINITY, f64::min)
            .sqrt();
        let mut best = (from, f64::INFINITY);
        let mut i = i0;
        while i <= i1 {
            // Segments from `i` on that end within `reach` of point `i` are farther than
            // `bound` (less a margin for rounding, so that no tie is skipped).
            let reach = d2(self.points[i]).sqrt() - bound - 1e-9;
            if reach > 0.0 {
                let (until, at) = (self.arc[i] + reach, i);
                while i <= i1 && self.arc[i + 1] < until {
                    i += 1;
                }
                if i > at {
                    continue;
                }
            }
            let (t, q) = project(p, self.points[i], self.points[i + 1]);
            let d = d2(q);
            if d < best.1 {
                best = (self.arc[i] + t * (self.arc[i + 1] - self.arc[i]), d);
                bound = bound.min(d.sqrt());
            }
            i += 1;
        }
        (best.0, best.1.sqrt())
    }

    /// Distance from `p` to the plan between arc lengths `from` and `from + window`.
    pub fn distance(&self, p: [f64; 2], from: f64, window: f64) -> f64 {
        self.locate(p, from, window).1
    }

    /// The point at arc length `s` (clamped to the plan).
    pub fn point_at(&self, s: f64) -> [f64; 2] {
        match self.points.len() {
            0 => [0.0; 2],
            1 => self.points[0],
            _ => {
                let i = self.segment_at(s.clamp(0.0, self.length()));
                let (a, b) = (self.points[i], self.points[i + 1]);
                let seg = self.arc[i + 1] - self.arc[i];
                let t = if seg > 0.0 {
                    ((s - self.arc[i]) / seg).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])]
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn projection_and_lookahead() {
        let mut p = PlanPath::default();
        p.set(&[
            [0.0, 0.0, 0.0],
            [2.0, 0.0, 0.0],
            [2.0, 0.0, 0.0],
            [2.0, 0.0, 3.0],
        ]);
        assert_eq!(p.points.len(), 3, "duplicate dropped");
        assert!((p.length() - 5.0).abs() < 1e-12);
        let (s, d) = p.locate([1.0, 0.5], 0.0, 10.0);
        assert!((s - 1.0).abs() < 1e-12 && (d - 0.5).abs() < 1e-12);
        let q = p.point_at(3.0);
        assert!((q[0] - 2.0).abs() < 1e-12 && (q[1] - 1.0).abs() < 1e-12);
        assert_eq!(p.point_at(99.0), [2.0, 3.0]);
        // A window that starts past the first leg does not see it.
        let (s, _) = p.locate([1.0, 0.1], 2.5, 1.0);
        assert!(s >= 2.0);
    }

    /// `locate` skips segments by a bound; it must find what looking at every one finds.
    fn locate_every_segment(p: &PlanPath, q: [f64; 2], from: f64, window: f64) -> (f64, f64) {
        let (i0, i1) = (p.segment_at(from), p.segment_at(from + window));
        let mut best = (from, f64::INFINITY);
        for i in i0..=i1 {
            let (t, on) = project(q, p.points[i], p.points[i + 1]);
            let d = dist(q, on);
            if d < best.1 {
                best = (p.arc[i] + t * (p.arc[i + 1] - p.arc[i]), d);
            }
        }
        best
    }

    proptest::proptest! {
        #[test]
        fn locate_finds_what_every_segment_finds(
            turns in proptest::collection::vec(-1.5f64..1.5, 2..120),
            step in 0.01f64..0.5,
            q in (-3.0f64..3.0, -3.0f64..3.0),
            from in 0.0f64..10.0,
            window in 0.0f64..5.0,
        ) {
            // A winding path of short legs, as a plan kept clear at the map's cell size.
            let (mut yaw, mut at) = (0.0f64, [0.0, 0.0, 0.0]);
            let mut waypoints = vec![at];
            for t in turns {
                yaw += t;
                at = [at[0] + step * yaw.cos(), 0.0, at[2] + step * yaw.sin()];
                waypoints.push(at);
            }
            let mut p = PlanPath::default();
            p.set(&waypoints);
            let (s, d) = p.locate([q.0, q.1], from, window);
            let (s_all, d_all) = locate_every_segment(&p, [q.0, q.1], from, window);
            proptest::prop_assert!((d - d_all).abs() < 1e-12, "{d} {d_all}");
            proptest::prop_assert!((s - s_all).abs() < 1e-9, "{s} {s_all}");
        }
    }

    /// Kept clear, the plan is sampled along its legs and every sample but the goal moved;
    /// done again (a new map), it starts from the plan as sent, not the moved one.
    #[test]
    fn kept_clear_the_goal_stays_and_the_rest_moves_from_the_plan_as_sent() {
        let mut p = PlanPath::default();
        p.set(&[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 0.0, 0.5]]);
        let up = |q: [f64; 2]| [q[0], q[1] + 0.1];
        for _ in 0..2 {
            p.keep_clear(0.25, up);
            let want = [
                [0.0, 0.1],
                [0.25, 0.1],
                [0.5, 0.1],
                [0.75, 0.1],
                [1.0, 0.1],
                [1.0, 0.35],
                [1.0, 0.5],
            ];
            assert_eq!(p.points.len(), want.len(), "{:?}", p.points);
            for (q, w) in p.points.iter().zip(want) {
                assert!(dist(*q, w) < 1e-12, "{:?}", p.points);
            }
            let along: f64 = want.windows(2).map(|w| dist(w[0], w[1])).sum();
            assert!(
                (p.length() - along).abs() < 1e-12,
                "arc lengths of the moved plan"
            );
        }
        // A waypoint a million kilometres off: sampled coarsely, not into 2e10 points.
        p.set(&[[0.0, 0.0, 0.0], [1e9, 0.0, 0.0], [1e9, 0.0, 1.0]]);
        p.keep_clear(0.05, up);
        assert!(
            p.points.len() <= MAX_CLEAR_SAMPLES + 3,
            "{}",
            p.points.len()
        );
        assert_eq!(p.points.last(), Some(&[1e9, 1.0]));
    }
}
