//! Heavy work off a node's event loop: [`spawn_worker`] starts a thread with its own iceoryx2
//! node (an iceoryx2 node belongs to the thread that made it) and a job queue, so that the
//! event loop keeps its heartbeat and its inputs while the network runs, a map is projected
//! or a frame is rendered. The worker says when it is ready (its model loaded), and while it
//! works on a job it is `busy` since that job came: the node's heartbeat carries that, so
//! the supervisor can tell a worker that hangs from one that works. A worker's latest-value
//! senders ([`WorkerContext::keep_latest`]) reach late subscribers while it waits for jobs.
//! Dropping the [`Worker`] closes its queue, waits for the thread and logs how it ended.

use super::bus::{Bus, IpcError, Latest, Names};
use super::health::{Health, WorkerState};
use super::node::{NodeHarness, HEARTBEAT_PERIOD};
use crossbeam_channel::{RecvTimeoutError, TrySendError};
use navone_runtime::clock::monotonic_ns;
use std::cell::RefCell;
use std::fmt::Display;
use std::rc::Rc;
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

/// How many jobs may wait for the worker.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Queue {
    /// Up to this many; [`Worker::offer`] refuses more.
    Bounded(usize),
    /// Any number (the worker folds them together itself).
    Unbounded,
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
    latest: RefCell<Vec<Rc<dyn Latest>>>,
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
        self.health.set_ready();
    }

    /// Keeps `sender`'s last sample reaching late subscribers while the worker waits.
    pub fn keep_latest<S: Latest + 'static>(&self, sender: S) -> Rc<S> {
        let s = Rc::new(sender);
        self.latest.borrow_mut().push(s.clone());
        s
    }

    /// Waits for a job for at most `timeout` (for ever with `None`), idle meanwhile, and
    /// refreshes the kept senders every heartbeat period while it waits.
    fn wait(&self, timeout: Option<Duration>) -> Next<J> {
        self.health.mark_idle();
        let until = timeout.map(|t| std::time::Instant::now() + t);
        loop {
            let slice = match until {
                Some(u) => u.saturating_duration_since(std::time::Instant::now()),
                None => HEARTBEAT_PERIOD,
            }
            .min(HEARTBEAT_PERIOD);
            match self.jobs.recv_timeout(slice) {
                Ok(job) => {
                    self.health.mark_busy();
                    return Next::Job(job);
                }
                Err(RecvTimeoutError::Disconnected) => return Next::Closed,
                Err(RecvTimeoutError::Timeout) => {
                    for s in self.latest.borrow().iter() {
                        s.update_connections();
                    }
                    if until.is_some_and(|u| std::time::Instant::now() >= u) {
                        return Next::Timeout;
                    }
                }
            }
        }
    }

    /// Waits for the next job (idle meanwhile); `None` once the node closed the queue.
    pub fn next(&self) -> Option<J> {
        match self.wait(None) {
            Next::Job(j) => Some(j),
            _ => None,
        }
    }

    /// Waits at most `timeout` for the next job (idle meanwhile).
    pub fn next_within(&self, timeout: Duration) -> Next<J> {
        self.wait(Some(timeout))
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
    let health = Arc::new(Health::default());
    node.watch_worker(health.clone());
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
                        latest: RefCell::new(Vec::new()),
                    };
                    body(ctx).map_err(|e| format!("{e:#}"))
                });
            shared.mark_idle();
            match outcome {
                Ok(()) => shared.set_ended(),
                Err(e) => {
                    tracing::error!("{label}: {e}");
                    shared.fail(e);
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
        let state = self.health.state();
        let running = matches!(state, WorkerState::Starting | WorkerState::Ready);
        if running && self.thread.as_ref().is_some_and(|t| t.is_finished()) {
            return WorkerState::Ended; // it panicked
        }
        state
    }

    /// Why the worker failed (its body's error), once it has.
    pub fn failure(&self) -> Option<String> {
        self.health.failure()
    }

    /// How long the current job has been running; `None` while idle.
    pub fn busy_for(&self) -> Option<Duration> {
        let since = self.health.busy_since_ns();
        (since != 0).then(|| Duration::from_nanos(monotonic_ns().saturating_sub(since)))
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
