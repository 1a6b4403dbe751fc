//! The sparse voxel grid the frames are fused into: 1 cm voxels (by default) keyed by
//! their integer index, grouped into 2.56 m chunks that each hold their own small hash
//! table with 32-bit keys, so that a voxel costs about 12 bytes plus table slack and no
//! single table ever re-allocates the whole map at once. Each voxel keeps its mean colour,
//! a point count and a majority-vote label.

use rustc_hash::FxHashMap;
use std::collections::hash_map::Entry;

/// Label value of a voxel that never received one.
pub const NO_LABEL: u8 = u8::MAX;
/// log2 of the chunk edge in voxels.
const CHUNK_BITS: u32 = 8;
const CHUNK_MASK: i64 = (1 << CHUNK_BITS) - 1;

/// One voxel: running mean colour, count (saturating at 255), and a Boyer–Moore majority
/// label (the label and its lead over the others).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Voxel {
    pub rgb: [u8; 3],
    pub count: u8,
    pub label: u8,
    lead: u8,
}

impl Voxel {
    pub fn new(rgb: [u8; 3], label: u8) -> Self {
        Self {
            rgb,
            count: 1,
            label,
            lead: 1,
        }
    }

    pub fn add(&mut self, rgb: [u8; 3], label: u8) {
        let n = self.count as u16;
        for (m, c) in self.rgb.iter_mut().zip(rgb) {
            *m = ((*m as u16 * n + c as u16 + n.div_ceil(2)) / (n + 1)) as u8;
        }
        self.count = self.count.saturating_add(1);
        if label == NO_LABEL {
            return;
        }
        if self.label == label {
            self.lead = self.lead.saturating_add(1);
        } else if self.lead == 0 || self.label == NO_LABEL {
            self.label = label;
            self.lead = 1;
        } else {
            self.lead -= 1;
        }
    }
}

#[derive(Default)]
struct Chunk {
    voxels: FxHashMap<u32, Voxel>,
}

/// The sparse grid.
#[derive(Default)]
pub struct VoxelGrid {
    chunks: FxHashMap<[i32; 3], Chunk>,
    len: usize,
}

#[inline]
fn split(i: [i64; 3]) -> ([i32; 3], u32) {
    let chunk = i.map(|v| (v >> CHUNK_BITS) as i32);
    let local = (i[0] & CHUNK_MASK)
        | ((i[1] & CHUNK_MASK) << CHUNK_BITS)
        | ((i[2] & CHUNK_MASK) << (2 * CHUNK_BITS));
    (chunk, local as u32)
}

impl VoxelGrid {
    /// Adds one observation to voxel `index`.
    #[inline]
    pub fn add(&mut self, index: [i64; 3], rgb: [u8; 3], label: u8) {
        let (chunk, local) = split(index);
        let voxels = &mut self.chunks.entry(chunk).or_default().voxels;
        match voxels.entry(local) {
            Entry::Occupied(mut v) => v.get_mut().add(rgb, label),
            Entry::Vacant(v) => {
                v.insert(Voxel::new(rgb, label));
                self.len += 1;
            }
        }
    }

    /// Adds a batch of observations that tend to share chunks (one image's points): the
    /// chunk is looked up once per run of consecutive points in the same chunk.
    pub fn add_batch(&mut self, points: &[([i64; 3], [u8; 3], u8)]) {
        let mut rest = points;
        while let Some(&(first, _, _)) = rest.first() {
            let key = split(first).0;
            let run = rest
                .iter()
                .position(|p| split(p.0).0 != key)
                .unwrap_or(rest.len());
            let voxels = &mut self.chunks.entry(key).or_default().voxels;
            for &(index, rgb, label) in &rest[..run] {
                match voxels.entry(split(index).1) {
                    Entry::Occupied(mut v) => v.get_mut().add(rgb, label),
                    Entry::Vacant(v) => {
                        v.insert(Voxel::new(rgb, label));
                        self.len += 1;
                    }
                }
            }
            rest = &rest[run..];
        }
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Calls `f` with every voxel's index and content.
    pub fn for_each(&self, mut f: impl FnMut([i64; 3], &Voxel)) {
        for (chunk, c) in &self.chunks {
            let base = chunk.map(|v| (v as i64) << CHUNK_BITS);
            for (&local, v) in &c.voxels {
                let l = local as i64;
                f(
                    [
                        base[0] + (l & CHUNK_MASK),
                        base[1] + ((l >> CHUNK_BITS) & CHUNK_MASK),
                        base[2] + ((l >> (2 * CHUNK_BITS)) & CHUNK_MASK),
                    ],
                    v,
                );
            }
        }
    }

    /// Bytes held by the tables (capacity, not length).
    pub fn heap_bytes(&self) -> usize {
        let slot = std::mem::size_of::<(u32, Voxel)>() + 1;
        let chunk_slot = std::mem::size_of::<([i32; 3], Chunk)>() + 1;
        self.chunks.capacity() * chunk_slot
            + self
                .chunks
                .values()
                .map(|c| c.voxels.capacity() * slot)
                .sum::<usize>()
    }
}
