//! The DWA local controller that drives the robot along NavOne's waypoints in the world
//! frame of `navone-runtime` (its critics one module each under `critics`), and offline
//! driving of a simulated unicycle along plans. The `navone-controller` binary adds the
//! controller node and the command line.

pub mod config;
pub mod critics;
pub mod dwa;
pub mod field;
pub mod follow;
pub mod intake;
pub mod plan;
pub mod replay;
pub mod report;

pub use config::ControllerConfig;
pub use dwa::{BlockReason, Command, Dwa, Status, StepOutput, StopReason};
pub use intake::PlanIntake;
