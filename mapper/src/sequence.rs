//! Fusing a whole TUM-layout sequence: frames are decoded in parallel a batch at a time
//! (PNG decoding costs more than integration) and integrated in order.

use crate::mapper::{Mapper, MapperError};
use navone_rgbd::{RgbdError, RgbdFrame, Sequence};
use rayon::prelude::*;
use thiserror::Error;

#[derive(Debug, Error)]
pub enum SequenceError {
    #[error(transparent)]
    Read(#[from] RgbdError),
    #[error(transparent)]
    Map(#[from] MapperError),
}

/// Frames decoded per batch.
const BATCH: usize = 16;

/// Integrates every frame of `seq`, calling `progress` after each with the frame count.
pub fn integrate_sequence(
    mapper: &mut Mapper,
    seq: &Sequence,
    mut progress: impl FnMut(usize),
) -> Result<usize, SequenceError> {
    let mut points = 0;
    for start in (0..seq.frames.len()).step_by(BATCH) {
        let end = (start + BATCH).min(seq.frames.len());
        let frames: Vec<RgbdFrame> = (start..end)
            .into_par_iter()
            .map(|i| seq.load(i))
            .collect::<Result<_, _>>()?;
        for (k, f) in frames.iter().enumerate() {
            points += mapper.integrate(&f.view(&seq.camera))?;
            progress(start + k + 1);
        }
    }
    Ok(points)
}
