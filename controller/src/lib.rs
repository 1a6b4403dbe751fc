//! The DWA local controller that drives the robot along NavOne's waypoints in the world
//! frame of `navone-runtime`, and offline driving of a simulated unicycle along plans.

pub mod config;
pub mod critics;
pub mod dwa;
pub mod field;
pub mod follow;
pub mod plan;

pub use config::ControllerConfig;
pub use dwa::{BlockReason, Command, Dwa, Status, StepOutput, StopReason};
