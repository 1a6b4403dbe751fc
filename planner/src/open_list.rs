//! The A* open list: a binary min-heap of `(key, cell)` entries kept as two arrays, keys and
//! cells, with the frontier below a moving cut and the entries far above it parked unsorted.
//!
//! Two things make it cheaper than `BinaryHeap<Reverse<(u64, u32)>>` for the search:
//! - A pop walks the hole down to a leaf comparing keys only — one 64-bit compare per level,
//!   eight keys to a cache line — and then sifts the last entry up (the bottom-up variant:
//!   the last entry usually belongs near the bottom). Entries of equal keys come out in an
//!   order fixed by the sequence of operations, not by cell.
//! - A search's open list holds the frontier it is working through, whose keys lie close
//!   together, and the cells it rejected (an obstacle, a low-probability cell beside the
//!   predicted path), whose keys lie far above and which are mostly never popped. Those wait
//!   in a vector, so that they do not deepen the heap.
//!
//! Keys are popped smallest first for any sequence of keys, monotone or not (the paper's
//! heuristic is inconsistent, so its keys are not).

/// A binary min-heap on `u64` keys with a `u32` payload, in two parallel arrays.
#[derive(Default)]
struct Heap {
    keys: Vec<u64>,
    cells: Vec<u32>,
}

impl Heap {
    fn with_capacity(capacity: usize) -> Self {
        Heap {
            keys: Vec::with_capacity(capacity),
            cells: Vec::with_capacity(capacity),
        }
    }

    fn clear(&mut self) {
        self.keys.clear();
        self.cells.clear();
    }

    fn is_empty(&self) -> bool {
        self.keys.is_empty()
    }

    fn push(&mut self, key: u64, cell: u32) {
        self.keys.push(key);
        self.cells.push(cell);
        self.sift_up(self.keys.len() - 1, key, cell);
    }

    /// Moves the hole at `i` up until `key` fits, then puts the entry there.
    fn sift_up(&mut self, mut i: usize, key: u64, cell: u32) {
        while i > 0 {
            let parent = (i - 1) / 2;
            if self.keys[parent] <= key {
                break;
            }
            self.keys[i] = self.keys[parent];
            self.cells[i] = self.cells[parent];
            i = parent;
        }
        self.keys[i] = key;
        self.cells[i] = cell;
    }

    fn pop(&mut self) -> Option<(u64, u32)> {
        let top = (*self.keys.first()?, self.cells[0]);
        let (key, cell) = (self.keys.pop()?, self.cells.pop()?);
        let n = self.keys.len();
        if n == 0 {
            return Some(top);
        }
        // The hole at the root follows the smaller child down to a leaf (branch-free choice).
        let mut i = 0;
        loop {
            let left = 2 * i + 1;
            if left + 1 < n {
                let child = left + usize::from(self.keys[left + 1] < self.keys[left]);
                self.keys[i] = self.keys[child];
                self.cells[i] = self.cells[child];
                i = child;
            } else {
                if left < n {
                    self.keys[i] = self.keys[left];
                    self.cells[i] = self.cells[left];
                    i = left;
                }
                break;
            }
        }
        self.sift_up(i, key, cell);
        Some(top)
    }
}

#[derive(Default)]
pub struct OpenList {
    /// Entries with keys below `cut`.
    near: Heap,
    /// Entries with keys at or above `cut`, in no order.
    far: Vec<(u64, u32)>,
    cut: f64,
    /// How far above the smallest parked key the next cut goes.
    window: f64,
}

impl OpenList {
    /// Room for `capacity` entries in each part, so that a search of up to that many entries
    /// allocates nothing.
    pub fn with_capacity(capacity: usize) -> Self {
        OpenList {
            near: Heap::with_capacity(capacity),
            far: Vec::with_capacity(capacity),
            cut: 0.0,
            window: 1.0,
        }
    }

    /// Empties the list for a search whose keys start at `key` and grow in steps of about
    /// `scale` (the smallest step cost).
    pub fn reset(&mut self, key: f64, scale: f64) {
        self.near.clear();
        self.far.clear();
        self.window = 16.0 * scale;
        self.cut = key + self.window;
    }

    /// Adds a cell under a non-negative key (which orders like its bits).
    pub fn push(&mut self, key: f64, cell: u32) {
        if key < self.cut {
            self.near.push(key.to_bits(), cell);
        } else {
            self.far.push((key.to_bits(), cell));
        }
    }

    /// An entry with the smallest key, as `(key bits, cell)`.
    pub fn pop(&mut self) -> Option<(u64, u32)> {
        if self.near.is_empty() {
            self.refill();
        }
        self.near.pop()
    }

    /// Moves the parked entries below a new cut, one window above the smallest, into the heap.
    /// A refill that moves few of many parked entries doubles the window, so that refills stay
    /// rare whatever the spread of the keys.
    fn refill(&mut self) {
        let Some(&(min, _)) = self.far.iter().min() else {
            return;
        };
        self.cut = f64::from_bits(min) + self.window;
        let cut = self.cut.to_bits();
        let mut i = 0;
        while i < self.far.len() {
            if self.far[i].0 < cut {
                let (key, cell) = self.far.swap_remove(i);
                self.near.push(key, cell);
            } else {
                i += 1;
            }
        }
        if self.near.keys.len() < 64 && self.far.len() > 16 * self.near.keys.len() {
            self.window *= 2.0;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::cmp::Reverse;
    use std::collections::BinaryHeap;

    /// Interleaved pushes and pops of random keys, rising, falling and flat, close together
    /// and far apart: every pop has the key a plain binary heap pops, and the same entries
    /// come out in the end.
    #[test]
    fn pops_the_smallest_key_like_one_heap() {
        let mut seed = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            seed
        };
        for (spread, drift) in [(1.0, 0.0), (1000.0, 0.0), (5.0, 0.5), (0.01, -0.001)] {
            let mut ours = OpenList::with_capacity(16);
            let mut plain = BinaryHeap::new();
            let (mut ours_out, mut plain_out) = (Vec::new(), Vec::new());
            ours.reset(100.0, 1.0);
            let mut base = 100.0f64;
            for step in 0..20_000u32 {
                if next() % 3 != 0 {
                    // Mostly close keys, now and then one far above (a rejected cell); a
                    // coarse grid of keys makes ties common.
                    let far = if next() % 8 == 0 { 500.0 * spread } else { 0.0 };
                    let key = (base + spread * (next() % 64) as f64 / 64.0 + far).max(0.0);
                    let cell = (next() % 1024) as u32;
                    ours.push(key, cell);
                    plain.push(Reverse((key.to_bits(), cell)));
                } else {
                    let (a, b) = (ours.pop(), plain.pop().map(|Reverse(e)| e));
                    assert_eq!(a.map(|e| e.0), b.map(|e| e.0), "step {step}");
                    ours_out.extend(a);
                    plain_out.extend(b);
                }
                base += drift;
            }
            while let Some(Reverse(e)) = plain.pop() {
                let a = ours.pop();
                assert_eq!(a.map(|e| e.0), Some(e.0));
                ours_out.extend(a);
                plain_out.push(e);
            }
            assert_eq!(ours.pop(), None);
            ours_out.sort_unstable();
            plain_out.sort_unstable();
            assert_eq!(ours_out, plain_out);
        }
    }
}
