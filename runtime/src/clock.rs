//! The clocks of the loop. Every stamp that decides staleness (poses, commands and their
//! deadlines, plans, heartbeats) is `CLOCK_MONOTONIC`, which every process of one machine
//! shares and which no NTP step or manual change moves; wall-clock time is for logs, file
//! names and recordings only.

/// A stamp this far ahead of the receiver's clock is still accepted (the sender read the
/// same clock a moment later than the receiver will); anything further is from the future.
pub const FUTURE_TOLERANCE_NS: u64 = 50_000_000;

fn read(clock: libc::clockid_t) -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; both clocks always exist on Linux.
    unsafe { libc::clock_gettime(clock, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Nanoseconds of `CLOCK_MONOTONIC` (since boot, the same in every process).
pub fn monotonic_ns() -> u64 {
    read(libc::CLOCK_MONOTONIC)
}

/// Seconds of `CLOCK_MONOTONIC`.
pub fn monotonic_s() -> f64 {
    monotonic_ns() as f64 * 1e-9
}

/// Nanoseconds since the Unix epoch (wall clock: logs, recordings, file names).
pub fn wall_ns() -> u64 {
    read(libc::CLOCK_REALTIME)
}

/// Whether `stamp_ns` (monotonic) lies further in the future than the tolerance.
pub fn from_the_future(stamp_ns: u64, now_ns: u64) -> bool {
    stamp_ns > now_ns.saturating_add(FUTURE_TOLERANCE_NS)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_monotonic_clock_never_goes_back_and_is_not_the_wall_clock() {
        let a = monotonic_ns();
        let b = monotonic_ns();
        assert!(b >= a);
        // Since boot, not since 1970.
        assert!(wall_ns() > a * 2, "wall {} vs monotonic {a}", wall_ns());
        assert!(!from_the_future(a + FUTURE_TOLERANCE_NS, a));
        assert!(from_the_future(a + FUTURE_TOLERANCE_NS + 1, a));
        assert!(from_the_future(u64::MAX, a));
    }
}
