//! Which planner a command runs (`--planner oracle|blind|navone`) and loading it: the one
//! choice `eval` and the planner node share.

use crate::baselines::{Blind, Oracle};
use crate::infer::{InferError, NavOnePlanner};
use crate::planner::Planner;
use crate::text::dir_for;
use candle_core::Device;
use navone_runtime::{DatasetLayout, EpisodeError};
use std::path::Path;
use thiserror::Error;

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PlannerKind {
    /// Plans on the episode's own reference path (checks the metrics end to end).
    Oracle,
    /// Ignores the instruction: a random free goal at a plausible distance.
    Blind,
    /// The NavOne network with a checkpoint.
    Navone,
}

#[derive(Debug, Error)]
pub enum LoadError {
    #[error("loading {path}: {source}")]
    Checkpoint {
        path: String,
        source: Box<InferError>,
    },
    #[error("--planner blind needs a dataset (it draws path lengths from its training split)")]
    NoDataset,
    #[error(transparent)]
    Dataset(#[from] EpisodeError),
}

impl PlannerKind {
    /// The planner; `data` is the dataset (for `blind`'s path lengths), `seed` seeds `blind`.
    pub fn load(
        self,
        checkpoint: &Path,
        data: Option<&DatasetLayout>,
        seed: u64,
    ) -> Result<Box<dyn Planner>, LoadError> {
        Ok(match self {
            PlannerKind::Oracle => Box::new(Oracle::default()),
            PlannerKind::Blind => Box::new(Blind::from_dataset(
                data.ok_or(LoadError::NoDataset)?,
                seed,
            )?),
            PlannerKind::Navone => Box::new(Self::navone(checkpoint)?),
        })
    }

    /// The NavOne planner from `checkpoint` and the fetched text encoder ([`dir_for`]), on
    /// the CPU.
    pub fn navone(checkpoint: &Path) -> Result<NavOnePlanner, LoadError> {
        NavOnePlanner::load(checkpoint, &dir_for(Some(checkpoint)), &Device::Cpu).map_err(|e| {
            LoadError::Checkpoint {
                path: checkpoint.display().to_string(),
                source: Box::new(e),
            }
        })
    }
}
