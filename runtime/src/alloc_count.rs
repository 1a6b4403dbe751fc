//! A global allocator that counts allocations, for tests that prove a hot path (a control
//! step, a replan) allocates nothing:
//! `#[global_allocator] static A: CountingAllocator = CountingAllocator;` then compare
//! [`allocations`] before and after. Each thread counts its own: the test harness's threads
//! (its timers, its output capture) allocate as they please beside the code under test.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

thread_local! {
    // Const-initialised: reading it never allocates (it is read inside the allocator).
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

fn count() {
    // During thread teardown the counter may be gone: that allocation is not counted.
    let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
}

/// The system allocator, counting every `alloc` and `realloc` on the thread that makes it.
pub struct CountingAllocator;

unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        count();
        unsafe { System.realloc(p, l, n) }
    }
}

/// Allocations the calling thread has made so far.
pub fn allocations() -> usize {
    ALLOCATIONS.with(Cell::get)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[global_allocator]
    static GLOBAL: CountingAllocator = CountingAllocator;

    #[test]
    fn this_threads_allocations_count_and_another_threads_do_not() {
        let before = allocations();
        let v = std::hint::black_box(vec![1u8; 64]);
        assert_eq!(allocations() - before, 1);
        let before = allocations();
        std::thread::scope(|s| {
            s.spawn(|| std::hint::black_box(vec![2u8; 64]).len());
        });
        // Spawning a thread allocates here too; the vector on the other thread does not.
        let spawned = allocations() - before;
        let before = allocations();
        std::thread::scope(|s| {
            s.spawn(|| std::hint::black_box(vec![vec![3u8; 64]; 8]).len());
        });
        assert_eq!(allocations() - before, spawned, "{}", v.len());
    }
}
