//! The NavOne planner: the frozen text encoder, the NavOne network (its layers, fused CPU
//! kernels, checkpoints and inference copy), the path extractor (A*), dense probability maps
//! and their targets, the planners every model is compared with, training, the evaluation
//! harness and the benchmarks' library parts. The `navone-planner` binary puts a command line
//! and the planner node on top.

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
