//! The simulator: synthetic houses and their maps, the dataset, the egocentric renderer, the
//! simulated robot, its camera and pose replay. It stands on the runtime, RGB-D frames, IPC,
//! the recording and the frontier search; it must not depend on another node or the supervisor.
//!
//! The houses are single-floor with the structure of Matterport3D scenes (rooms, doors,
//! MP3D-41 furniture), with RGB / semantic / occupancy maps, and an R2R-TopDown-style dataset
//! of episodes whose instructions describe their paths.

pub mod camera_node;
pub mod dataset;
pub mod episodes;
pub mod furnish;
pub mod grid;
pub mod house;
pub mod instruction;
pub mod layout;
pub mod paint;
pub mod palette;
pub mod rect;
pub mod render;
pub mod robot;
pub mod rooms;
pub mod show;
pub mod stats;
