//! Training NavOne: the objective, the optimiser and schedule, the data, the loop.

pub mod augment;
pub mod data;
pub mod losses;
pub mod optim;
pub mod trainer;
