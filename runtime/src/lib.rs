//! The NavOne ground every process stands on: world-frame geometry, top-down maps and scene
//! folders, episodes, categories, metrics, the clock, the robot's body, config and file helpers.
//! It must depend on no other NavOne crate and on no transport (iceoryx2, DDS, MCAP).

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
pub mod geometry;
pub mod logging;
pub mod map;
pub mod memory;
pub mod metrics;
pub mod occupancy;
pub mod progress;
pub mod raster;
pub mod realtime;
pub mod ron_file;
pub mod scene;
pub mod unicycle;

pub use categories::{Category, CATEGORIES, FLOOR, NUM_CATEGORIES, VOID, WALL};
pub use dataset::{DatasetLayout, SPLITS};
pub use episode::{Episode, EpisodeError, EpisodeFile, Goal, Instruction};
pub use geometry::{GridTransform, Pixel, Pose};
pub use map::{MapError, MapMeta, TopDownMap};
pub use metrics::{EpisodeMetrics, MetricsSummary, SUCCESS_DISTANCE_M};
pub use occupancy::{Occupancy, UnknownCells};
pub use scene::SceneError;
