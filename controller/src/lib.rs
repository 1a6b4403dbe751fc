//! The DWA local controller that drives the robot along NavOne's waypoints (its critics one
//! module each under `critics`), its replay along a recording, and offline driving of a unicycle.
//! It stands on the runtime, the IPC layer and the recording; it must not depend on another node
//! or the supervisor. The `navone-controller` binary adds the controller node and the command line.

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
