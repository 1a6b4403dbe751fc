//! The NavOne planner: the text encoder, the NavOne network, the path extractor (A*), the
//! baselines, training, evaluation and the planner node's parts. It stands on the runtime, the
//! IPC layer and the frontier search; it must not depend on another node or the supervisor.
//!
//! The network's parts are its layers, fused CPU kernels, checkpoints and inference copy; the
//! extractor reads dense probability maps and their targets. The `navone-planner` binary
//! puts a command line and the planner node on top.

pub mod baselines;
pub mod bench;
pub mod eval;
pub mod explore;
pub mod extract;
pub mod figure;
pub mod infer;
pub mod inputs;
pub mod kind;
pub mod model;
pub mod noise;
pub mod open_list;
pub mod planner;
pub mod prob_map;
pub mod targets;
pub mod text;
pub mod train;

pub use extract::{CostModel, Extraction, Extractor, Grid};
pub use kind::PlannerKind;
pub use planner::{Plan, PlanError, PlanRequest, Planner};
