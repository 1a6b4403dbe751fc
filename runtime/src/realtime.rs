//! Real-time scheduling for the processes on the control path (the controller, the robot's
//! driver): `SCHED_FIFO` at a priority, so that a woken node runs at once instead of
//! waiting behind whatever else the machine runs. Nodes never spin, so a real-time node
//! only takes the CPU while it has work; the kernel keeps 5 % of every second for the rest
//! (`/proc/sys/kernel/sched_rt_runtime_us`) in any case. A launch config asks for it per node
//! (`realtime_priority`), and the supervisor checks before anything starts that the kernel
//! will grant it.

use thiserror::Error;

/// The highest `SCHED_FIFO` priority Linux has (the lowest is 1).
pub const MAX_PRIORITY: u8 = 99;

#[derive(Debug, Error)]
pub enum RealtimeError {
    #[error(
        "real-time priority {0} is out of range; SCHED_FIFO priorities are 1 to {MAX_PRIORITY}"
    )]
    Range(u8),
    #[error("real-time priority {priority}: this user may not use SCHED_FIFO (no CAP_SYS_NICE, and the rtprio limit, `ulimit -r`, is {limit}); raise the limit (e.g. `@robot - rtprio 50` in /etc/security/limits.conf) or run without a real-time priority")]
    NotPermitted { priority: u8, limit: u64 },
    #[error("real-time priority {priority}: {source}")]
    Os {
        priority: u8,
        source: std::io::Error,
    },
}

/// Whether a process started by this one may run at `priority`: a forked child tries it
/// and exits, so that the answer is the kernel's (a capability or an rtprio limit, and a
/// real-time budget in this control group) and this process keeps its own scheduling.
pub fn check(priority: u8) -> Result<(), RealtimeError> {
    if priority == 0 || priority > MAX_PRIORITY {
        return Err(RealtimeError::Range(priority));
    }
    match probe(priority) {
        Ok(()) => Ok(()),
        Err(e) if e.raw_os_error() == Some(libc::EPERM) => Err(RealtimeError::NotPermitted {
            priority,
            limit: rtprio_limit(),
        }),
        Err(source) => Err(RealtimeError::Os { priority, source }),
    }
}

/// Forks a child that sets `SCHED_FIFO` on itself and exits with the error number (0 when
/// granted).
fn probe(priority: u8) -> std::io::Result<()> {
    // SAFETY: the child calls only async-signal-safe functions (sched_setscheduler, _exit)
    // before it exits; the parent waits for it.
    let pid = unsafe { libc::fork() };
    if pid < 0 {
        return Err(std::io::Error::last_os_error());
    }
    if pid == 0 {
        let code = set_fifo(priority).map_or_else(|e| e.raw_os_error().unwrap_or(1), |()| 0);
        // SAFETY: ends the child at once, running nothing of the parent's.
        unsafe { libc::_exit(code) }
    }
    let mut status = 0;
    // SAFETY: waits for the child just forked.
    if unsafe { libc::waitpid(pid, &mut status, 0) } != pid {
        return Err(std::io::Error::last_os_error());
    }
    match libc::WIFEXITED(status).then(|| libc::WEXITSTATUS(status)) {
        Some(0) => Ok(()),
        Some(code) => Err(std::io::Error::from_raw_os_error(code)),
        None => Err(std::io::Error::other("the probe process did not exit")),
    }
}

/// Puts the calling process under `SCHED_FIFO` at `priority`. Async-signal-safe (one system
/// call): a supervisor calls it between fork and exec.
pub fn set_fifo(priority: u8) -> std::io::Result<()> {
    let param = libc::sched_param {
        sched_priority: i32::from(priority),
    };
    // SAFETY: sched_setscheduler reads the parameter struct it is given, for this process.
    if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } != 0 {
        return Err(std::io::Error::last_os_error());
    }
    Ok(())
}

/// [`check`], then [`set_fifo`], for a process that raises itself (a bench).
pub fn enter(priority: u8) -> Result<(), RealtimeError> {
    check(priority)?;
    set_fifo(priority).map_err(|source| RealtimeError::Os { priority, source })
}

/// The soft `RLIMIT_RTPRIO` (0 when unreadable).
fn rtprio_limit() -> u64 {
    let mut r = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: getrlimit writes the struct it is given.
    if unsafe { libc::getrlimit(libc::RLIMIT_RTPRIO, &mut r) } != 0 {
        return 0;
    }
    r.rlim_cur
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn priorities_outside_fifo_range_are_refused_by_value() {
        for p in [0, 100, 255] {
            let e = check(p).unwrap_err().to_string();
            assert!(
                e.contains(&format!("priority {p}")) && e.contains("1 to 99"),
                "{e}"
            );
        }
    }

    #[test]
    fn a_process_started_at_a_priority_the_check_grants_runs_under_fifo() {
        use std::os::unix::process::CommandExt;
        let granted = check(10);
        let mut cmd = std::process::Command::new("sleep");
        cmd.arg("2");
        // SAFETY: set_fifo is one system call, async-signal-safe.
        unsafe { cmd.pre_exec(|| set_fifo(10)) };
        match (granted, cmd.spawn()) {
            (Ok(()), Ok(mut child)) => {
                // Fields after the command's closing parenthesis: rt_priority is the 40th
                // field of the line, policy the 41st (1 = SCHED_FIFO).
                let stat = std::fs::read_to_string(format!("/proc/{}/stat", child.id())).unwrap();
                let f: Vec<&str> = stat[stat.rfind(')').unwrap() + 2..].split(' ').collect();
                child.kill().ok();
                child.wait().ok();
                assert_eq!((f[37], f[38]), ("10", "1"), "rt_priority and policy");
            }
            (Err(RealtimeError::NotPermitted { .. }), Err(e)) => {
                assert_eq!(e.raw_os_error(), Some(libc::EPERM), "{e}");
            }
            (check, spawn) => panic!(
                "the check and the kernel disagree: {check:?}, spawn {:?}",
                spawn.map(|c| c.id())
            ),
        }
    }
}
