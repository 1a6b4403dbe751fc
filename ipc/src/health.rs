//! What a worker shares with the node that started it: where it stands, why it failed, and
//! since when it has been busy on its current job, which the node's heartbeat carries so
//! that the supervisor can tell a worker that hangs from one that works.

use navone_runtime::clock::monotonic_ns;
use std::sync::atomic::{AtomicU64, AtomicU8, Ordering};
use std::sync::Mutex;

/// Where a worker stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WorkerState {
    /// Setting up (loading a model); no job has been taken yet.
    Starting,
    /// Set up and taking jobs.
    Ready,
    /// Its set-up or a job failed and it has stopped.
    Failed,
    /// It has returned (its queue was closed) or panicked.
    Ended,
}

/// 0, so that `Health::default()` is a worker starting.
const STARTING: u8 = 0;
const READY: u8 = 1;
const FAILED: u8 = 2;
const ENDED: u8 = 3;

/// State shared between a worker's thread, its handle and its node.
#[derive(Debug, Default)]
pub(crate) struct Health {
    state: AtomicU8,
    /// Why the worker failed, once it has.
    failure: Mutex<Option<String>>,
    /// `CLOCK_MONOTONIC` at which the current job came, ns; 0 while idle.
    busy_since: AtomicU64,
}

impl Health {
    pub(crate) fn state(&self) -> WorkerState {
        match self.state.load(Ordering::Acquire) {
            STARTING => WorkerState::Starting,
            READY => WorkerState::Ready,
            FAILED => WorkerState::Failed,
            _ => WorkerState::Ended,
        }
    }

    pub(crate) fn set_ready(&self) {
        self.state.store(READY, Ordering::Release);
    }

    pub(crate) fn set_ended(&self) {
        self.state.store(ENDED, Ordering::Release);
    }

    pub(crate) fn fail(&self, why: String) {
        if let Ok(mut f) = self.failure.lock() {
            *f = Some(why);
        }
        self.state.store(FAILED, Ordering::Release);
    }

    pub(crate) fn failure(&self) -> Option<String> {
        self.failure.lock().ok()?.clone()
    }

    pub(crate) fn mark_busy(&self) {
        self.busy_since
            .store(monotonic_ns().max(1), Ordering::Release);
    }

    pub(crate) fn mark_idle(&self) {
        self.busy_since.store(0, Ordering::Release);
    }

    /// When the current job came (`CLOCK_MONOTONIC`, ns); 0 while idle.
    pub(crate) fn busy_since_ns(&self) -> u64 {
        self.busy_since.load(Ordering::Acquire)
    }
}
