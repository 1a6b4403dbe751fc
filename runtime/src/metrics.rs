//! Navigation metrics of the paper (§5.1), in metres on the ground plane: success rate (final
//! position within 3 m of the goal), SPL = S·l / max(p, l), trajectory length and
//! navigation error; and the nearest-rank quantile the reports use.

use crate::episode::path_length_xz;
use serde::{Deserialize, Serialize};

/// Success threshold of R2R(-CE): final position within 3 m of the goal.
pub const SUCCESS_DISTANCE_M: f64 = 3.0;

/// Metrics of one episode.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EpisodeMetrics {
    pub success: bool,
    /// Success weighted by path length, in [0, 1].
    pub spl: f64,
    /// Length `p` of the driven (or predicted) path in metres.
    pub trajectory_length: f64,
    /// Euclidean ground-plane distance from the final position to the goal, metres.
    pub navigation_error: f64,
    /// Shortest-path length `l` from start to goal, metres.
    pub shortest_length: f64,
}

impl EpisodeMetrics {
    /// Scores a path (`[x, y, z]` points, start first) against the goal and the shortest
    /// path length `l`. An empty path scores as standing still at nothing: NE infinite.
    pub fn score(path: &[[f64; 3]], goal: [f64; 3], shortest_length: f64) -> Self {
        let trajectory_length = path_length_xz(path);
        let navigation_error = path
            .last()
            .map(|p| (p[0] - goal[0]).hypot(p[2] - goal[2]))
            .unwrap_or(f64::INFINITY);
        let success = navigation_error <= SUCCESS_DISTANCE_M;
        let denom = trajectory_length.max(shortest_length);
        let spl = if success && denom > 0.0 {
            shortest_length / denom
        } else if success {
            1.0
        } else {
            0.0
        };
        Self {
            success,
            spl,
            trajectory_length,
            navigation_error,
            shortest_length,
        }
    }
}

/// Means over a set of episodes, as the paper's tables report them (SR and SPL as
/// fractions; multiply by 100 for percent).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MetricsSummary {
    pub episodes: usize,
    pub sr: f64,
    pub spl: f64,
    pub tl: f64,
    pub ne: f64,
}

impl MetricsSummary {
    pub fn aggregate<'a>(items: impl IntoIterator<Item = &'a EpisodeMetrics>) -> Self {
        let mut n = 0usize;
        let (mut sr, mut spl, mut tl, mut ne) = (0.0, 0.0, 0.0, 0.0);
        for m in items {
            n += 1;
            sr += m.success as u8 as f64;
            spl += m.spl;
            tl += m.trajectory_length;
            ne += m.navigation_error;
        }
        let d = n.max(1) as f64;
        Self {
            episodes: n,
            sr: sr / d,
            spl: spl / d,
            tl: tl / d,
            ne: ne / d,
        }
    }
}

/// The `q`-quantile (0..=1) of `values` by nearest rank.
pub fn quantile(values: &[f64], q: f64) -> f64 {
    if values.is_empty() {
        return f64::NAN;
    }
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let rank = ((q * v.len() as f64).ceil() as usize).clamp(1, v.len());
    v[rank - 1]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_by_nearest_rank() {
        let v = [5.0, 1.0, 4.0, 2.0, 3.0];
        assert_eq!(quantile(&v, 0.5), 3.0);
        assert_eq!(quantile(&v, 0.9), 5.0);
        assert_eq!(quantile(&v, 0.0), 1.0);
        assert!(quantile(&[], 0.5).is_nan());
    }

    #[test]
    fn metrics_on_hand_computed_episodes() {
        // Drove 4 m + 3 m = 7 m, ends 1 m from the goal; shortest path 5 m.
        let path = [[0.0, 0.0, 0.0], [4.0, 0.0, 0.0], [4.0, 0.0, 3.0]];
        let m = EpisodeMetrics::score(&path, [4.0, 0.0, 4.0], 5.0);
        assert!(m.success);
        assert!((m.trajectory_length - 7.0).abs() < 1e-12);
        assert!((m.navigation_error - 1.0).abs() < 1e-12);
        assert!((m.spl - 5.0 / 7.0).abs() < 1e-12);
        // Shorter than the shortest path (ended early within 3 m): SPL = l / l = 1.
        let m2 = EpisodeMetrics::score(&path[..2], [4.0, 0.0, 2.9], 6.0);
        assert!(m2.success && (m2.spl - 1.0).abs() < 1e-12);
        // 3.5 m away: failure, SPL 0. Exactly 3 m counts as success.
        let m3 = EpisodeMetrics::score(&path, [4.0, 0.0, 6.5], 5.0);
        assert!(!m3.success && m3.spl == 0.0);
        let m4 = EpisodeMetrics::score(&path, [4.0, 0.0, 6.0], 5.0);
        assert!(m4.success);
        let s = MetricsSummary::aggregate(&[m, m2, m3]);
        assert_eq!(s.episodes, 3);
        assert!((s.sr - 2.0 / 3.0).abs() < 1e-12);
        assert!((s.spl - (5.0 / 7.0 + 1.0) / 3.0).abs() < 1e-12);
        assert!((s.ne - (1.0 + 2.9 + 3.5) / 3.0).abs() < 1e-9);
        assert!((s.tl - (7.0 + 4.0 + 7.0) / 3.0).abs() < 1e-12);
    }
}
