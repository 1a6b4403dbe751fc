//! NavOne's mapper: posed camera frames (or a coloured point cloud) → the top-down maps the
//! planner reads, and their score against the true house. It stands on the runtime, RGB-D
//! frames and the IPC layer; it must not depend on another node or the supervisor.
//!
//! The paper's Appendix A.1 Steps 3–6 and A.2 Stage 3, with the pieces around them: the voxel
//! grid, the floor fit, the projection, the ADE20K → MP3D table, PLY input and the scene /
//! ROS map output.

pub mod ade20k;
pub mod config;
pub mod depth;
pub mod floor;
pub mod mapper;
pub mod output;
pub mod ply;
pub mod project;
pub mod score;
pub mod segment;
pub mod sequence;
pub mod voxels;

pub use config::{LabelSet, MapperConfig};
pub use mapper::{Mapper, MapperError, Snapshot};
