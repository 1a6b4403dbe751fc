//! Heavy work off a node's event loop: [`spawn_worker`] starts a thread with its own iceoryx2
//! node (an iceoryx2 node belongs to the thread that made it) and a job queue, so that the
//! event loop keeps its heartbeat and its inputs while the network runs, a map is projected
//! or a frame is rendered. The worker says when it is ready (its model loaded), and while it
//! works on a job it is `busy` since that job came, which the node can report and watch.
//! Dropping the [`Worker`] closes its queue, waits for the thread and logs how it ended.

use super::bus::{Bus, IpcError, Names};
use super::node::NodeHarness;
use crossbeam_channel::{RecvTimeoutError, TrySendError};
use std::fmt::Display;
use std::sync::atomic::{AtomicU64, AtomicU8, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// How many jobs may wait for the worker.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Queue {
    /// Up to this many; [`Worker::offer`] refuses more.
    Bounded(usize),
    /// Any number (the worker folds them together itself).
    Unbounded,
}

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

/// What became of a job offered to a bounded queue.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Offer {
    Taken,
    /// The queue was full: the job was dropped.
    Full,
    /// The worker has stopped.
    Gone,
}

const STARTING: u8 = 0;
const READY: u8 = 1;
const FAILED: u8 = 2;
const ENDED: u8 = 3;

/// State shared between a worker and its node.
struct Health {
    state: AtomicU8,
    /// Nanoseconds since `epoch` at which the current job came, plus one; 0 while idle.
    busy_since: AtomicU64,
    epoch: Instant,
}

impl Health {
    fn mark_busy(&self) {
        let ns = self.epoch.elapsed().as_nanos() as u64;
        self.busy_since.store(ns + 1, Ordering::Release);
    }

    fn mark_idle(&self) {
        self.busy_since.store(0, Ordering::Release);
    }
}

/// The node's handle on its worker.
pub struct Worker<J> {
    name: String,
    jobs: Option<crossbeam_channel::Sender<J>>,
    thread: Option<JoinHandle<()>>,
    health: Arc<Health>,
}

/// What the worker's body gets: its own bus, the loop's channel names and its jobs.
pub struct WorkerContext<J> {
    pub bus: Bus,
    pub names: Names,
    jobs: crossbeam_channel::Receiver<J>,
    health: Arc<Health>,
}

/// The outcome of waiting for a job with a timeout.
#[derive(Debug)]
pub enum Next<J> {
    Job(J),
    Timeout,
    /// The node closed the queue: the worker should return.
    Closed,
}

impl<J> WorkerContext<J> {
    /// Says that set-up is done: [`Worker::state`] becomes `Ready`.
    pub fn ready(&self) {
        self.health.state.store(READY, Ordering::Release);
    }

    /// Waits for the next job (idle meanwhile); `None` once the node closed the queue.
    pub fn next(&self) -> Option<J> {
        self.health.mark_idle();
        let job = self.jobs.recv().ok()?;
        self.health.mark_busy();
        Some(job)
    }

    /// Waits at most `timeout` for the next job (idle meanwhile).
    pub fn next_within(&self, timeout: Duration) -> Next<J> {
        self.health.mark_idle();
        match self.jobs.recv_timeout(timeout) {
            Ok(job) => {
                self.health.mark_busy();
                Next::Job(job)
            }
            Err(RecvTimeoutError::Timeout) => Next::Timeout,
            Err(RecvTimeoutError::Disconnected) => Next::Closed,
        }
    }

    /// A job that is already waiting, without waiting (to fold queued jobs into one).
    pub fn try_next(&self) -> Option<J> {
        self.jobs.try_recv().ok()
    }
}

/// Starts worker `name` of `node`: `body` runs on its own thread with a [`WorkerContext`]
/// whose bus is the iceoryx2 node `<namespace>_<node>_<name>`. An error `body` returns is
/// logged and leaves the worker `Failed`.
pub fn spawn_worker<J, E, F>(
    node: &NodeHarness,
    name: &str,
    queue: Queue,
    body: F,
) -> Result<Worker<J>, IpcError>
where
    J: Send + 'static,
    E: Display + 'static,
    F: FnOnce(WorkerContext<J>) -> Result<(), E> + Send + 'static,
{
    let (tx, rx) = match queue {
        Queue::Bounded(n) => crossbeam_channel::bounded(n),
        Queue::Unbounded => crossbeam_channel::unbounded(),
    };
    let health = Arc::new(Health {
        state: AtomicU8::new(STARTING),
        busy_since: AtomicU64::new(0),
        epoch: Instant::now(),
    });
    let full_name = format!("{}: {name}", node.role().name);
    let bus_name = format!("{}_{}_{name}", node.names().namespace(), node.role().name);
    let names = node.names().clone();
    let shared = health.clone();
    let label = full_name.clone();
    let thread = std::thread::Builder::new()
        .name(format!("{}-{name}", node.role().name))
        .spawn(move || {
            let outcome = Bus::new(&bus_name)
                .map_err(|e| e.to_string())
                .and_then(|bus| {
                    let ctx = WorkerContext {
                        bus,
                        names,
                        jobs: rx,
                        health: shared.clone(),
                    };
                    body(ctx).map_err(|e| format!("{e:#}"))
                });
            shared.mark_idle();
            match outcome {
                Ok(()) => shared.state.store(ENDED, Ordering::Release),
                Err(e) => {
                    tracing::error!("{label}: {e}");
                    shared.state.store(FAILED, Ordering::Release);
                }
            }
        })
        .map_err(|e| IpcError::Service {
            what: "worker thread",
            service: full_name.clone(),
            detail: e.to_string(),
        })?;
    Ok(Worker {
        name: full_name,
        jobs: Some(tx),
        thread: Some(thread),
        health,
    })
}

impl<J> Worker<J> {
    pub fn state(&self) -> WorkerState {
        if self.thread.as_ref().is_some_and(|t| t.is_finished())
            && self.health.state.load(Ordering::Acquire) < FAILED
        {
            return WorkerState::Ended; // it panicked
        }
        match self.health.state.load(Ordering::Acquire) {
            STARTING => WorkerState::Starting,
            READY => WorkerState::Ready,
            FAILED => WorkerState::Failed,
            _ => WorkerState::Ended,
        }
    }

    /// How long the current job has been running; `None` while idle.
    pub fn busy_for(&self) -> Option<Duration> {
        let since = self.health.busy_since.load(Ordering::Acquire);
        (since != 0).then(|| {
            let now = self.health.epoch.elapsed().as_nanos() as u64;
            Duration::from_nanos(now.saturating_sub(since - 1))
        })
    }

    /// Queues a job, waiting for room in a bounded queue; `false` once the worker stopped.
    pub fn send(&self, job: J) -> bool {
        self.jobs.as_ref().is_some_and(|tx| tx.send(job).is_ok())
    }

    /// Queues a job if there is room now; otherwise drops it.
    pub fn offer(&self, job: J) -> Offer {
        match self.jobs.as_ref().map(|tx| tx.try_send(job)) {
            Some(Ok(())) => Offer::Taken,
            Some(Err(TrySendError::Full(_))) => Offer::Full,
            Some(Err(TrySendError::Disconnected(_))) | None => Offer::Gone,
        }
    }
}

impl<J> Drop for Worker<J> {
    fn drop(&mut self) {
        self.jobs = None;
        if let Some(t) = self.thread.take() {
            if t.join().is_err() {
                tracing::error!("{}: the worker thread panicked", self.name);
            }
        }
    }
}
