//! The NavOne ground that every process stands on: the world-frame geometry, the top-down
//! map and its scene folder, R2R-CE episode files, the MP3D-41 category table, the
//! navigation metrics of the paper (§5.1), the format of a loop's recording, and the IPC
//! layer: message layouts, channels, the node harness and its workers. The supervisor that
//! launches and watches the nodes is its own crate (`navone-supervisor`) on top of this one.

pub mod alloc_count;
pub mod atomic_file;
pub mod body;
pub mod categories;
pub mod cli;
pub mod clock;
pub mod dataset;
pub mod episode;
pub mod exit;
pub mod extent;
pub mod frontier;
pub mod geometry;
pub mod ipc;
pub mod logging;
pub mod map;
pub mod map_score;
pub mod memory;
pub mod metrics;
pub mod occupancy;
pub mod progress;
pub mod raster;
pub mod realtime;
pub mod recording;
pub mod rgbd;
pub mod ron_file;
pub mod scene;
pub mod tum;
pub mod unicycle;

pub use categories::{Category, CATEGORIES, FLOOR, NUM_CATEGORIES, VOID, WALL};
pub use dataset::{DatasetLayout, SPLITS};
pub use episode::{Episode, EpisodeError, EpisodeFile, Goal, Instruction};
pub use geometry::{GridTransform, Pixel, Pose};
pub use map::{MapError, MapMeta, TopDownMap};
pub use metrics::{EpisodeMetrics, MetricsSummary, SUCCESS_DISTANCE_M};
pub use occupancy::{Occupancy, UnknownCells};
pub use scene::SceneError;
