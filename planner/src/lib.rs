//! The NavOne planner: path extractor (A*), dense probability maps and their targets, the
//! planners every model is compared with, and the evaluation harness. The text encoder,
//! network and training land with their issues.

pub mod baselines;
pub mod bench;
pub mod eval;
pub mod extract;
pub mod figure;
pub mod infer;
pub mod inputs;
pub mod model;
pub mod noise;
pub mod open_list;
pub mod planner;
pub mod prob_map;
pub mod targets;
pub mod text;
pub mod train;

pub use extract::{CostModel, Extraction, Extractor, Grid};
pub use planner::{Plan, PlanError, PlanRequest, Planner};
