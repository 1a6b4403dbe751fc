//! The extractor's promise to the runtime: once its workspace has seen a map size, replanning
//! allocates nothing. Counted with a global allocator that tallies every allocation.

use navone_planner::bench::BenchGrid;
use navone_planner::extract::{CostModel, Extraction, Extractor};
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;
static ALLOCS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.realloc(p, l, n) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn replanning_on_one_map_size_allocates_nothing() {
    let b = BenchGrid::building(128, 3);
    let g = b.grid();
    let mut ex = Extractor::new();
    let mut out = Extraction::default();
    for model in [CostModel::Paper, CostModel::Geometric] {
        ex.extract_into(&g, b.start, model, &mut out).unwrap();
    }
    let before = ALLOCS.load(Ordering::Relaxed);
    for k in 0..20 {
        let model = if k % 2 == 0 {
            CostModel::Paper
        } else {
            CostModel::Geometric
        };
        // Starts vary, as they do when the robot replans from where it is.
        let start = (b.start.0 + (k % 5) as i64, b.start.1 + (k % 3) as i64);
        ex.extract_into(&g, start, model, &mut out).unwrap();
    }
    assert_eq!(ALLOCS.load(Ordering::Relaxed) - before, 0);
    assert!(out.path.len() > 100);
}
