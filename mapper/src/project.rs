//! Orthographic projection of the aligned voxel grid: each 1 cm column keeps the top-most
//! voxel of the floor-level band (what a camera looking straight down at the band sees);
//! each output cell then takes the mean colour and the majority label of its observed
//! columns, and is free iff that label is floor (paper, Steps 3–5) or, without labels,
//! iff most of its columns hold floor points and nothing up to the robot's height; a cell
//! none of whose columns saw anything is unknown. Optionally the floor under the robot
//! (which no camera sees) is marked free from the camera poses. Voxels seen too seldom are
//! left out, optionally but for those in cells where nothing saw floor (the tops of things).

use crate::config::MapperConfig;
use crate::voxels::{Voxel, VoxelGrid, NO_LABEL};
use image::{GrayImage, Luma, Rgb, RgbImage};
use nalgebra::{Isometry3, Point3, Vector3};
use navone_runtime::map::{OCC_FREE, OCC_OBSTACLE, OCC_UNKNOWN};
use navone_runtime::{MapMeta, TopDownMap, FLOOR, NUM_CATEGORIES, VOID};

#[derive(Clone, Copy)]
struct Column {
    top: f32,
    rgb: [u8; 3],
    label: u8,
    floor: bool,
    obstacle: bool,
}

const EMPTY: Column = Column {
    top: f32::NEG_INFINITY,
    rgb: [0; 3],
    label: NO_LABEL,
    floor: false,
    obstacle: false,
};

/// The voxel lattice anchored at the grid anchor, seen through `align` (raw → floor at
/// Y = 0).
struct Lattice<'a> {
    align: &'a Isometry3<f64>,
    anchor: (f64, f64),
    voxel: f64,
}

impl Lattice<'_> {
    /// The aligned centre of voxel `i`.
    fn centre(&self, i: [i64; 3]) -> Point3<f64> {
        let ((ax, az), v) = (self.anchor, self.voxel);
        let p = Point3::new(
            ax + (i[0] as f64 + 0.5) * v,
            (i[1] as f64 + 0.5) * v,
            az + (i[2] as f64 + 0.5) * v,
        );
        self.align * p
    }

    /// Column `(c, r)` of an aligned point.
    fn col_of(&self, x: f64, z: f64) -> (i64, i64) {
        let ((ax, az), v) = (self.anchor, self.voxel);
        (((x - ax) / v).floor() as i64, ((z - az) / v).floor() as i64)
    }

    /// The columns a disc of `radius` around `(x, z)` spans: `(c0, r0), (c1, r1)`.
    fn disc(&self, (x, z): (f64, f64), radius: f64) -> ((i64, i64), (i64, i64)) {
        (
            self.col_of(x - radius, z - radius),
            self.col_of(x + radius, z + radius),
        )
    }
}

/// The columns of the output's extent: `cw × ch` from column `(c0, r0)`, whole blocks of `k`
/// columns per output cell.
struct Columns {
    cols: Vec<Column>,
    c0: i64,
    r0: i64,
    cw: i64,
    k: i64,
}

impl Columns {
    fn at(&mut self, c: i64, r: i64) -> &mut Column {
        &mut self.cols[((r - self.r0) * self.cw + (c - self.c0)) as usize]
    }

    /// The output cell (row-major index) of column `(c, r)`.
    fn cell_of(&self, c: i64, r: i64) -> usize {
        let k = self.k;
        (((r - self.r0) / k) * (self.cw / k) + (c - self.c0) / k) as usize
    }

    /// Per output cell, whether any of its columns holds floor.
    fn cells_with_floor(&self) -> Vec<bool> {
        let mut cells = vec![false; self.cols.len() / (self.k * self.k) as usize];
        for (i, col) in self.cols.iter().enumerate() {
            let (r, c) = (i as i64 / self.cw, i as i64 % self.cw);
            cells[self.cell_of(c + self.c0, r + self.r0)] |= col.floor;
        }
        cells
    }
}

/// Projects the voxels (in their raw frame) through `align` (raw → floor at Y = 0); `None`
/// when no voxel falls in the band. Unobserved columns within `cfg.footprint_radius_m` of a
/// camera's ground point (`cameras`, raw frame) are floor: the robot stood there.
pub fn project(
    grid: &VoxelGrid,
    align: &Isometry3<f64>,
    cfg: &MapperConfig,
    cameras: &[Vector3<f64>],
) -> Option<TopDownMap> {
    let lattice = Lattice {
        align,
        anchor: cfg.grid_anchor,
        voxel: cfg.voxel_m,
    };
    let footprint = cfg.footprint_radius_m;
    let feet: Vec<(f64, f64)> = if footprint > 0.0 {
        cameras
            .iter()
            .map(|c| {
                let p = align * Point3::from(*c);
                (p.x, p.z)
            })
            .collect()
    } else {
        Vec::new()
    };
    let mut columns = columns(grid, &lattice, cfg, &feet)?;
    fill_columns(grid, &lattice, cfg, &mut columns);
    mark_feet(&lattice, footprint, &feet, &mut columns);
    let (w, h, rgb, sem, occ) = cells(&columns);
    let meta = MapMeta {
        meters_per_pixel: cfg.output_m,
        origin_x: cfg.grid_anchor.0 + columns.c0 as f64 * cfg.voxel_m,
        origin_z: cfg.grid_anchor.1 + columns.r0 as f64 * cfg.voxel_m,
        width: w,
        height: h,
        floor_y: 0.0,
    };
    TopDownMap::new(meta, rgb, sem, occ).ok()
}

/// Empty columns over the extent of the band's voxels and the cameras' footprints, aligned
/// to whole output cells; `None` when no voxel falls in the band.
fn columns(
    grid: &VoxelGrid,
    lattice: &Lattice,
    cfg: &MapperConfig,
    feet: &[(f64, f64)],
) -> Option<Columns> {
    let (lo, hi) = cfg.band;
    let mut min = (i64::MAX, i64::MAX);
    let mut max = (i64::MIN, i64::MIN);
    grid.for_each(|i, _| {
        let p = lattice.centre(i);
        if p.y >= lo && p.y <= hi {
            let (c, r) = lattice.col_of(p.x, p.z);
            min = (min.0.min(c), min.1.min(r));
            max = (max.0.max(c), max.1.max(r));
        }
    });
    if min.0 > max.0 {
        return None;
    }
    for &foot in feet {
        let ((a, b), (c, d)) = lattice.disc(foot, cfg.footprint_radius_m);
        min = (min.0.min(a), min.1.min(b));
        max = (max.0.max(c), max.1.max(d));
    }
    let k = cfg.ratio() as i64;
    let c0 = min.0.div_euclid(k) * k;
    let r0 = min.1.div_euclid(k) * k;
    let out_w = (max.0.div_euclid(k) * k - c0) / k + 1;
    let out_h = (max.1.div_euclid(k) * k - r0) / k + 1;
    let (cw, ch) = (out_w * k, out_h * k);
    Some(Columns {
        cols: vec![EMPTY; (cw * ch) as usize],
        c0,
        r0,
        cw,
        k,
    })
}

/// Each column keeps the top-most voxel of the band, and whether it holds floor and
/// anything up to the robot's height. Voxels seen fewer than `min_voxel_points` times are
/// left out, but for those seen `min_points_unseen_floor` times in an output cell where
/// nothing saw floor: the top of something standing there, which hides the floor below it
/// (a stereo mismatch over seen floor is dropped; a table top seen once over floor seen
/// below it waits for a second sighting).
fn fill_columns(grid: &VoxelGrid, lattice: &Lattice, cfg: &MapperConfig, columns: &mut Columns) {
    let (lo, hi) = cfg.band;
    let floor_tol = cfg.floor_tolerance_m;
    let weak = cfg.min_points_unseen_floor..cfg.min_voxel_points;
    // Places a voxel in its column, unless its output cell is one that `skip` marks.
    let place = |columns: &mut Columns, i: [i64; 3], vox: &Voxel, skip: &[bool]| {
        let p = lattice.centre(i);
        if p.y < lo || p.y > hi {
            return;
        }
        let (c, r) = lattice.col_of(p.x, p.z);
        if skip.get(columns.cell_of(c, r)) == Some(&true) {
            return;
        }
        let col = columns.at(c, r);
        let y = p.y as f32;
        if y > col.top {
            col.top = y;
            col.rgb = vox.rgb;
            col.label = vox.label;
        }
        if p.y.abs() <= floor_tol {
            col.floor = true;
        } else if p.y > floor_tol && p.y <= cfg.robot_height_m {
            col.obstacle = true;
        }
    };
    // Floor voxels are exempt from the count: with multiview depth they come from the floor
    // plane, not from matching.
    grid.for_each(|i, vox| {
        if vox.count >= cfg.min_voxel_points || vox.label == FLOOR {
            place(columns, i, vox, &[]);
        }
    });
    if cfg.min_points_unseen_floor > 0 && !weak.is_empty() {
        let floor_cells = columns.cells_with_floor();
        grid.for_each(|i, vox| {
            if weak.contains(&vox.count) && vox.label != FLOOR {
                place(columns, i, vox, &floor_cells);
            }
        });
    }
}

/// Unobserved columns within `footprint` of a camera's ground point become floor.
fn mark_feet(lattice: &Lattice, footprint: f64, feet: &[(f64, f64)], columns: &mut Columns) {
    let ((ax, az), v) = (lattice.anchor, lattice.voxel);
    for &(x, z) in feet {
        let ((a, b), (c, d)) = lattice.disc((x, z), footprint);
        for r in b..=d {
            for cc in a..=c {
                let (cx, cz) = (ax + (cc as f64 + 0.5) * v, az + (r as f64 + 0.5) * v);
                let col = columns.at(cc, r);
                if (cx - x).hypot(cz - z) <= footprint && col.top == f32::NEG_INFINITY {
                    *col = Column {
                        top: 0.0,
                        rgb: [128; 3],
                        label: FLOOR,
                        floor: true,
                        obstacle: false,
                    };
                }
            }
        }
    }
}

/// The output layers: each cell the mean colour and the majority label of its observed
/// columns (without labels, floor if most columns hold floor and nothing above it); free
/// iff floor, unknown where nothing was seen. Returns the size and the three layers.
fn cells(columns: &Columns) -> (u32, u32, RgbImage, GrayImage, GrayImage) {
    let (k, cw) = (columns.k, columns.cw);
    let (out_w, out_h) = (cw / k, columns.cols.len() as i64 / cw / k);
    let (w, h) = (out_w as u32, out_h as u32);
    let mut rgb = RgbImage::new(w, h);
    let mut sem = GrayImage::new(w, h);
    let mut occ = GrayImage::from_pixel(w, h, Luma([OCC_UNKNOWN]));
    for orow in 0..out_h {
        for ocol in 0..out_w {
            let Some((mean, class)) = cell(columns, orow, ocol) else {
                continue;
            };
            let (x, y) = (ocol as u32, orow as u32);
            rgb.put_pixel(x, y, Rgb(mean));
            sem.put_pixel(x, y, Luma([class]));
            let free = class == FLOOR;
            occ.put_pixel(x, y, Luma([if free { OCC_FREE } else { OCC_OBSTACLE }]));
        }
    }
    (w, h, rgb, sem, occ)
}

/// The mean colour and the class of output cell `(orow, ocol)`; `None` when none of its
/// columns saw anything.
fn cell(columns: &Columns, orow: i64, ocol: i64) -> Option<([u8; 3], u8)> {
    let (k, cw) = (columns.k, columns.cw);
    let mut sum = [0u32; 3];
    let (mut n, mut floor_only, mut labelled) = (0u32, 0u32, 0u32);
    let mut votes = [0u32; NUM_CATEGORIES];
    for dr in 0..k {
        let base = ((orow * k + dr) * cw + ocol * k) as usize;
        for col in &columns.cols[base..base + k as usize] {
            if col.top == f32::NEG_INFINITY {
                continue;
            }
            n += 1;
            for (s, c) in sum.iter_mut().zip(col.rgb) {
                *s += c as u32;
            }
            floor_only += (col.floor && !col.obstacle) as u32;
            if (col.label as usize) < NUM_CATEGORIES {
                votes[col.label as usize] += 1;
                labelled += 1;
            }
        }
    }
    if n == 0 {
        return None;
    }
    let class = if labelled > 0 {
        // Ties go to the lower id, deterministically.
        let (best, _) = votes
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.cmp(b.1).then(b.0.cmp(&a.0)))
            .expect("41 categories");
        best as u8
    } else if 2 * floor_only > n {
        FLOOR
    } else {
        VOID
    };
    Some((sum.map(|s| ((s + n / 2) / n) as u8), class))
}
