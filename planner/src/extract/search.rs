//! The A* search of the extractor over 8-connected cells, monomorphised per cost model:
//! node records on huge pages, the open list, and the prefetches that hide the latency of
//! the neighbour rows.

use super::{CostModel, Extractor, Node, C_OBS, EPSILON, NEIGHBOURS};

pub(super) const SQRT2: f64 = std::f64::consts::SQRT_2;

/// `n` copies of `value` in memory that the kernel is asked to back with huge pages (on
/// Linux; elsewhere a plain vector). The node array spans megabytes that a search visits
/// sparsely, row above and row below, and with 4 KiB pages each of those rows is another
/// TLB entry.
pub(super) fn huge_page_vec<T: Clone>(n: usize, value: T) -> Vec<T> {
    let mut v = Vec::with_capacity(n);
    #[cfg(target_os = "linux")]
    {
        const HUGE: usize = 2 << 20;
        let start = v.as_ptr() as usize;
        let end = start + n * std::mem::size_of::<T>();
        let aligned = start.next_multiple_of(HUGE);
        if aligned + HUGE <= end {
            // SAFETY: advice on whole pages inside the vector's own allocation, which changes
            // how they are backed and not what they hold; a refusal leaves 4 KiB pages.
            unsafe {
                libc::madvise(
                    aligned as *mut libc::c_void,
                    (end - aligned) / HUGE * HUGE,
                    libc::MADV_HUGEPAGE,
                );
            }
        }
    }
    v.resize(n, value);
    v
}

impl Extractor {
    /// A* from `s` to `goal` under `model`; returns the number of cells expanded.
    pub(super) fn search(
        &mut self,
        model: CostModel,
        path_prob: &[f32],
        s: usize,
        goal: usize,
        p_max: f32,
    ) -> usize {
        match model {
            CostModel::Paper => self.search_with::<Paper>(path_prob, s, goal, p_max),
            CostModel::Geometric => self.search_with::<Geometric>(path_prob, s, goal, p_max),
        }
    }

    /// A* from `s` to `goal` under the cost model `M`; returns the number of cells expanded.
    /// Cell costs are computed as cells are reached; the smallest possible cell cost
    /// 1 / (max P + ε) scales the geometric heuristic.
    fn search_with<M: Model>(
        &mut self,
        path_prob: &[f32],
        s: usize,
        goal: usize,
        p_max: f32,
    ) -> usize {
        let (w, h) = (self.width, self.height);
        let c_min = 1.0 / (p_max as f64 + EPSILON as f64);
        let (gr, gc) = ((goal / w) as f64, (goal % w) as f64);
        let heuristic = |i: usize| -> f64 {
            let (dr, dc) = (((i / w) as f64 - gr).abs(), ((i % w) as f64 - gc).abs());
            M::heuristic(dr, dc, c_min)
        };
        let blocked = &self.blocked[..w * h];
        let path_prob = &path_prob[..w * h];
        let cost = |v: usize| -> f64 {
            if blocked[v] {
                C_OBS as f64
            } else {
                (1.0 / (path_prob[v] + EPSILON)) as f64
            }
        };
        // Neighbour offsets of an interior cell, in the order of `NEIGHBOURS`.
        let offsets = NEIGHBOURS.map(|(dr, dc)| dr as isize * w as isize + dc as isize);
        let (reached, closed) = (2 * self.generation, 2 * self.generation + 1);
        let nodes = &mut self.nodes[..w * h];
        nodes[s] = Node {
            g: 0.0,
            parent: s as u32,
            mark: reached,
        };
        self.open.reset(heuristic(s), c_min);
        self.open.push(heuristic(s), s as u32);
        let mut expanded = 0;
        while let Some((_, u)) = self.open.pop() {
            let u = u as usize;
            if nodes[u].mark == closed {
                continue; // a stale entry of a cell closed through a cheaper one
            }
            nodes[u].mark = closed;
            expanded += 1;
            if u == goal {
                break;
            }
            let (r, c) = (u / w, u % w);
            let interior = r > 0 && c > 0 && r + 1 < h && c + 1 < w;
            let gu = nodes[u].g;
            for (k, (dr, dc)) in NEIGHBOURS.into_iter().enumerate() {
                let v = if interior {
                    u.wrapping_add_signed(offsets[k])
                } else {
                    let (nr, nc) = (r as i64 + dr, c as i64 + dc);
                    if nr < 0 || nc < 0 || nr >= h as i64 || nc >= w as i64 {
                        continue;
                    }
                    nr as usize * w + nc as usize
                };
                let node = nodes[v];
                if node.mark == closed {
                    continue;
                }
                let ng = gu + M::step(cost(v), k >= 4);
                if node.mark != reached || ng < node.g {
                    nodes[v] = Node {
                        g: ng,
                        parent: u as u32,
                        mark: reached,
                    };
                    self.open.push(ng + heuristic(v), v as u32);
                    // Expanding v will read the rows above and below it, which the passes
                    // over the probability maps have pushed out of the caches: ask for them
                    // now, while v waits in the open list.
                    for row in [v.wrapping_sub(w), v + w] {
                        prefetch(nodes, row);
                        prefetch(path_prob, row);
                    }
                }
            }
        }
        expanded
    }
}

/// Asks the CPU to bring the cache line of `s[i]` closer; nothing when `i` is out of bounds
/// or off x86-64. A hint only: it never faults and changes no value.
#[inline(always)]
fn prefetch<T>(s: &[T], i: usize) {
    #[cfg(target_arch = "x86_64")]
    if let Some(x) = s.get(i) {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        // SAFETY: a prefetch of an address inside `s`; it reads nothing architecturally.
        unsafe { _mm_prefetch::<_MM_HINT_T0>((x as *const T).cast::<i8>()) };
    }
}

/// How a cost model prices a step and estimates the cost still to go.
trait Model {
    /// The cost of stepping onto a cell of cost `cost`, diagonally or not.
    fn step(cost: f64, diagonal: bool) -> f64;
    /// The estimate from a cell `dr` rows and `dc` columns from the goal.
    fn heuristic(dr: f64, dc: f64, c_min: f64) -> f64;
}

/// `g(n') = g(n) + C(n')` with the Euclidean distance as the estimate (the paper).
struct Paper;

impl Model for Paper {
    fn step(cost: f64, _diagonal: bool) -> f64 {
        cost
    }
    fn heuristic(dr: f64, dc: f64, _c_min: f64) -> f64 {
        (dr * dr + dc * dc).sqrt()
    }
}

/// The cell cost times the step length, with the octile distance times the smallest cell
/// cost as the estimate: admissible and consistent.
struct Geometric;

impl Model for Geometric {
    fn step(cost: f64, diagonal: bool) -> f64 {
        if diagonal {
            cost * SQRT2
        } else {
            cost
        }
    }
    fn heuristic(dr: f64, dc: f64, c_min: f64) -> f64 {
        (dr.max(dc) + (SQRT2 - 1.0) * dr.min(dc)) * c_min
    }
}
