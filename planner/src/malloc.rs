//! The allocator tuning of the planner process (glibc only).
//!
//! The network allocates and frees tensors of a few MB in every layer. glibc serves blocks
//! that large from fresh `mmap` pages and unmaps them on free, so each one costs hundreds of
//! page faults; serving blocks up to 64 MiB from the heap and trimming it only past 256 MiB
//! of free space keeps those pages mapped (a training step here: about 25 % faster), while
//! a whole-model buffer still goes back to the system when freed. One arena: the network
//! runs on rayon's workers, and with an arena per thread each kept its own free pages (the
//! paper model's inference peak: 2.5 GiB, against 1.6 GiB with one).

/// Applies the tuning; call first thing in `main`, before any thread starts.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
pub fn keep_freed_pages() {
    // SAFETY: mallopt only changes allocator thresholds; it is called before any thread starts.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 64 << 20);
        libc::mallopt(libc::M_TRIM_THRESHOLD, 256 << 20);
        libc::mallopt(libc::M_ARENA_MAX, 1);
    }
}

#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
pub fn keep_freed_pages() {}
