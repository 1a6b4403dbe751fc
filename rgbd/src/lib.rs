//! Posed RGB-D frames and sequences in the TUM RGB-D layout, the pinhole intrinsics, and TUM
//! trajectories: what a camera gives the mapper, live or from a folder.
//! It stands on `navone-runtime` only; it must not depend on a transport, a node or the supervisor.

mod sequence;
pub mod tum;

pub use sequence::*;
