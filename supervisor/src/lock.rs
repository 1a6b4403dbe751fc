//! One supervisor per namespace: a lock file per namespace (`flock`, held for the whole
//! mission). A second supervisor on a namespace in use is refused, naming the namespace and
//! the holder's PID; the kernel drops the lock of a supervisor that dies, even by SIGKILL,
//! so the next one takes it over cleanly.

use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, Write};
use std::os::fd::AsRawFd;
use std::path::PathBuf;
use thiserror::Error;

#[derive(Debug, Error)]
pub enum LockError {
    #[error("namespace {namespace:?} is in use by the supervisor with PID {pid} (lock {path}); give another --namespace or stop that one")]
    Held {
        namespace: String,
        pid: String,
        path: PathBuf,
    },
    #[error("cannot open the namespace lock {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
}

/// The held lock of one namespace; released when dropped (or when the process dies).
pub struct NamespaceLock {
    _file: File,
}

/// Where the lock files live: beside iceoryx2's own files, per user.
fn lock_dir() -> PathBuf {
    std::env::temp_dir().join("navone-locks")
}

impl NamespaceLock {
    pub fn acquire(namespace: &str) -> Result<Self, LockError> {
        let path = lock_dir().join(format!("{namespace}.lock"));
        let io = |source| LockError::Io {
            path: path.clone(),
            source,
        };
        std::fs::create_dir_all(lock_dir()).map_err(io)?;
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(io)?;
        // SAFETY: flock on a descriptor we own.
        if unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } != 0 {
            let mut pid = String::new();
            let _ = file.read_to_string(&mut pid);
            return Err(LockError::Held {
                namespace: namespace.into(),
                pid: pid.trim().to_string(),
                path,
            });
        }
        file.set_len(0).map_err(io)?;
        file.rewind().map_err(io)?;
        write!(file, "{}", std::process::id()).map_err(io)?;
        Ok(Self { _file: file })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_holder_is_refused_and_the_lock_is_free_again_once_dropped() {
        let ns = format!("lock_test_{}", std::process::id());
        let first = NamespaceLock::acquire(&ns).unwrap();
        let err = NamespaceLock::acquire(&ns)
            .err()
            .expect("refused")
            .to_string();
        assert!(
            err.contains(&ns) && err.contains(&std::process::id().to_string()),
            "{err}"
        );
        drop(first);
        NamespaceLock::acquire(&ns).expect("free again");
    }
}
