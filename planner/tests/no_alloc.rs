//! The extractor's promise to the runtime: once its workspace has seen a map size, replanning
//! allocates nothing. Counted with a global allocator that tallies every allocation.

use navone_planner::bench::BenchGrid;
use navone_planner::extract::{CostModel, Extraction, Extractor};
use navone_runtime::alloc_count::{allocations, CountingAllocator};
#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

#[test]
fn replanning_on_one_map_size_allocates_nothing() {
    let b = BenchGrid::building(128, 3);
    let g = b.grid();
    let mut ex = Extractor::new();
    let mut out = Extraction::default();
    for model in [CostModel::Paper, CostModel::Geometric] {
        ex.extract_into(&g, b.start, model, &mut out).unwrap();
    }
    let before = allocations();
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
    assert_eq!(allocations() - before, 0);
    assert!(out.path.len() > 100);
}
