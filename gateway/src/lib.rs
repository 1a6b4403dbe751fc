//! `navone-gateway`: bridges chosen channels of a loop between iceoryx2 and zenoh key
//! expressions `navone/<namespace>/<topic>`. It stands on the runtime and the IPC layer
//! (iceoryx2 only through it); it must not depend on another node or the supervisor.
//!
//! Maps and camera frames cross too, so a node runs on another machine (the planner on a GPU
//! server) and a laptop watches a robot. The gateway is a node like the others (heartbeat,
//! rejected-message counts, it ends when its supervisor is lost); a topic goes one way per
//! gateway, so nothing echoes back.
//!
//! - `config`: the RON config (zenoh session, `export` and `import` topics);
//! - `wire`: a message's bytes on zenoh, its type check and clock shift;
//! - `export`: iceoryx2 → zenoh, in the node's event loop;
//! - `import`: zenoh → iceoryx2, a thread per topic.

pub mod config;
pub mod export;
pub mod import;
pub mod wire;

use config::{GatewayConfig, Topic};
use export::{Export, Exported};
use navone_ipc::messages::NodeState;
use navone_ipc::{Ended, IpcError, NodeHarness, NodeRole};
use std::time::Duration;
use thiserror::Error;
use zenoh::qos::CongestionControl;
use zenoh::Wait;

#[derive(Debug, Error)]
pub enum GatewayError {
    #[error(transparent)]
    Ipc(#[from] IpcError),
    #[error("zenoh: {0}")]
    Zenoh(String),
}

fn zenoh_err(what: &str) -> impl Fn(zenoh::Error) -> GatewayError + '_ {
    move |e| GatewayError::Zenoh(format!("{what}: {e}"))
}

/// How often rejections from the import threads are counted into the heartbeat.
const REJECTION_PERIOD: Duration = Duration::from_millis(100);
/// How long a starting gateway waits for the last message of a latched topic.
const HISTORY_TIMEOUT: Duration = Duration::from_secs(1);

/// Streams keep only what is newest when the link is slow; the rest wait for room.
fn congestion(t: Topic) -> CongestionControl {
    match t {
        Topic::Pose | Topic::CmdVel | Topic::ControllerStatus | Topic::Camera => {
            CongestionControl::Drop
        }
        Topic::Plan | Topic::Instruction | Topic::Replan | Topic::Map => CongestionControl::Block,
    }
}

fn export_of(
    node: &NodeHarness,
    session: &zenoh::Session,
    t: Topic,
    key: String,
) -> Result<Exported, GatewayError> {
    use export::{Fixed, Last, Slice};
    let out = session
        .declare_publisher(key.clone())
        .congestion_control(congestion(t))
        .wait()
        .map_err(zenoh_err(&key))?;
    let last = t.latched().then(Last::default);
    let queryable = match &last {
        Some(l) => {
            let l = l.clone();
            let q = session
                .declare_queryable(key.clone())
                .callback(move |query| l.answer(&query))
                .wait()
                .map_err(zenoh_err(&key))?;
            Some(q)
        }
        None => None,
    };
    let (bus, n) = (node.bus(), node.names());
    macro_rules! fixed {
        ($channel:expr) => {
            Box::new(Fixed {
                rx: bus.receiver(&$channel)?,
                out,
                last,
            })
        };
    }
    let e: Box<dyn Export> = match t {
        Topic::Pose => fixed!(n.pose()),
        Topic::Plan => fixed!(n.plan()),
        Topic::CmdVel => fixed!(n.velocity()),
        Topic::ControllerStatus => fixed!(n.controller_status()),
        Topic::Instruction => fixed!(n.instruction()),
        Topic::Replan => fixed!(n.replan()),
        Topic::Map => Box::new(Slice {
            rx: bus.map_receiver(&n.map())?,
            out,
            last,
        }),
        Topic::Camera => Box::new(Slice {
            rx: bus.frame_receiver(&n.camera())?,
            out,
            last,
        }),
    };
    Ok(Exported(e, queryable))
}

/// The last message of a latched topic, from a gateway that exports it (none in 1 s: none).
fn history(
    session: &zenoh::Session,
    key: &str,
) -> Result<Vec<zenoh::sample::Sample>, GatewayError> {
    let replies = session
        .get(key)
        .timeout(HISTORY_TIMEOUT)
        .wait()
        .map_err(zenoh_err(key))?;
    let mut out = Vec::new();
    while let Ok(reply) = replies.recv() {
        if let Ok(sample) = reply.into_result() {
            out.push(sample);
        }
    }
    Ok(out)
}

fn import_of(
    node: &NodeHarness,
    session: &zenoh::Session,
    t: Topic,
    key: String,
    rejections: &crossbeam_channel::Sender<import::Rejection>,
) -> Result<std::thread::JoinHandle<()>, GatewayError> {
    use import::{fixed, slice, ImportSpec};
    let sub = session
        .declare_subscriber(key.clone())
        .wait()
        .map_err(zenoh_err(&key))?;
    let n = node.names();
    let node_name = format!("{}_gateway_{}", n.namespace(), t.name());
    let rejections = rejections.clone();
    let history = match t.latched() {
        true => history(session, &key)?,
        false => vec![],
    };
    macro_rules! spec {
        ($channel:expr) => {
            ImportSpec {
                node_name,
                channel: $channel,
                sub,
                history,
                rejections,
            }
        };
    }
    match t {
        Topic::Pose => fixed(spec!(n.pose())),
        Topic::Plan => fixed(spec!(n.plan())),
        Topic::CmdVel => fixed(spec!(n.velocity())),
        Topic::ControllerStatus => fixed(spec!(n.controller_status())),
        Topic::Instruction => fixed(spec!(n.instruction())),
        Topic::Replan => fixed(spec!(n.replan())),
        Topic::Map => slice(spec!(n.map())),
        Topic::Camera => slice(spec!(n.camera())),
    }
}

/// Runs the gateway of the loop `NAVONE_NAMESPACE` names until a signal, or until its
/// supervisor, once seen, is lost.
pub fn run(cfg: &GatewayConfig) -> Result<Ended, GatewayError> {
    let node = NodeHarness::new(NodeRole::GATEWAY)?;
    let ns = cfg
        .zenoh_namespace
        .clone()
        .unwrap_or_else(|| node.names().namespace().to_string());
    let key = |t: Topic| format!("navone/{ns}/{}", t.name());
    let session = zenoh::open(cfg.zenoh().map_err(GatewayError::Zenoh)?)
        .wait()
        .map_err(zenoh_err("open the session"))?;
    let exports = cfg
        .export
        .iter()
        .map(|&t| export_of(&node, &session, t, key(t)))
        .collect::<Result<Vec<_>, _>>()?;
    let (rejected_tx, rejected_rx) = crossbeam_channel::unbounded();
    for &t in &cfg.import {
        import_of(&node, &session, t, key(t), &rejected_tx)?;
    }
    let wakeups = exports
        .iter()
        .map(|e| node.wake_on(e))
        .collect::<Result<Vec<_>, _>>()?;
    let tick = node.every(REJECTION_PERIOD)?;
    tracing::info!(
        "gateway: {} out, {} in, as navone/{ns}/*",
        names_of(&cfg.export),
        names_of(&cfg.import)
    );
    node.set_state(NodeState::READY);
    node.run(|wake| -> Result<(), GatewayError> {
        for (e, w) in exports.iter().zip(&wakeups) {
            if wake.fired(w) {
                e.0.forward(&node)?;
            }
        }
        if wake.fired(&tick) {
            for (channel, why) in rejected_rx.try_iter() {
                node.reject(&channel, why);
            }
        }
        Ok(())
    })
}

fn names_of(topics: &[Topic]) -> String {
    match topics {
        [] => "nothing".into(),
        _ => topics
            .iter()
            .map(|t| t.name())
            .collect::<Vec<_>>()
            .join(", "),
    }
}
