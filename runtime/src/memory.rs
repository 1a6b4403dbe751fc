//! Resident memory of this process, from `/proc/self/status` (Linux), for benchmarks that
//! report peak memory: the high-water mark, and its reset so that one process can measure
//! several phases.

/// Peak resident memory (VmHWM), MiB; `None` where `/proc` is not available.
pub fn peak_rss_mib() -> Option<f64> {
    status_mib("VmHWM:")
}

/// Current resident memory (VmRSS), MiB.
pub fn rss_mib() -> Option<f64> {
    status_mib("VmRSS:")
}

fn status_mib(key: &str) -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with(key))?;
    Some(line.split_whitespace().nth(1)?.parse::<f64>().ok()? / 1024.0)
}

/// Resets the peak to the current resident size (`/proc/self/clear_refs`, value 5);
/// returns whether the kernel accepted it.
pub fn reset_peak_rss() -> bool {
    std::fs::write("/proc/self/clear_refs", "5").is_ok()
}
