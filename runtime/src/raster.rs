//! Grid moves shared by every search and raster walk of the project: the 8-neighbourhood in
//! its one order, the cells of a disc, and the cells of a straight segment, the one
//! line-of-sight routine (the dataset's waypoint thinning and the extractor's shortcuts both
//! use it).

/// The 8 neighbours of a cell as `(row, col)` offsets: the 4 sides, then the diagonals.
/// Searches expand them in this order, which decides between paths of equal cost.
pub const NEIGHBOURS_8: [(i64, i64); 8] = [
    (-1, 0),
    (1, 0),
    (0, -1),
    (0, 1),
    (-1, -1),
    (-1, 1),
    (1, -1),
    (1, 1),
];

/// Calls `mark` with every cell of a `width × height` grid whose offset from `(r, c)` is
/// within `radius` cells.
pub fn disc(
    (width, height): (usize, usize),
    (r, c): (i64, i64),
    radius: f64,
    mut mark: impl FnMut(usize),
) {
    let reach = radius.ceil() as i64;
    for dr in -reach..=reach {
        for dc in -reach..=reach {
            if ((dr * dr + dc * dc) as f64) <= radius * radius {
                if let Some(j) = index((width, height), (r + dr, c + dc)) {
                    mark(j);
                }
            }
        }
    }
}

/// The row-major index of cell `(r, c)` of a `width × height` grid, if it is inside.
pub fn index((width, height): (usize, usize), (r, c): (i64, i64)) -> Option<usize> {
    (r >= 0 && c >= 0 && r < height as i64 && c < width as i64)
        .then(|| r as usize * width + c as usize)
}

/// The cells `(row, col)` of the segment between two cells, both ends included: Bresenham's
/// walk along the major axis, from the end with the smaller major coordinate, with the
/// error kept in integers (doubled, so that the half-step start needs no fraction). For
/// integer ends it visits exactly the cells of `imageproc`'s `BresenhamLineIter`, which
/// generated the dataset's waypoints.
#[derive(Debug, Clone)]
pub struct Segment {
    /// Position along the major and the minor axis.
    major: i64,
    minor: i64,
    end: i64,
    /// Doubled major and minor extents, and the doubled error.
    d_major2: i64,
    d_minor2: i64,
    error2: i64,
    step: i64,
    /// The major axis is the row axis.
    steep: bool,
}

/// The cells of the segment from `a` to `b` (`(row, col)`).
pub fn segment(a: (i64, i64), b: (i64, i64)) -> Segment {
    // In imageproc's terms x is the column and y the row.
    let (mut x0, mut y0, mut x1, mut y1) = (a.1, a.0, b.1, b.0);
    let steep = (y1 - y0).abs() > (x1 - x0).abs();
    if steep {
        std::mem::swap(&mut x0, &mut y0);
        std::mem::swap(&mut x1, &mut y1);
    }
    if x0 > x1 {
        std::mem::swap(&mut x0, &mut x1);
        std::mem::swap(&mut y0, &mut y1);
    }
    let dx = x1 - x0;
    Segment {
        major: x0,
        minor: y0,
        end: x1,
        d_major2: 2 * dx,
        d_minor2: 2 * (y1 - y0).abs(),
        error2: dx,
        step: if y0 < y1 { 1 } else { -1 },
        steep,
    }
}

impl Iterator for Segment {
    type Item = (i64, i64);

    #[inline]
    fn next(&mut self) -> Option<(i64, i64)> {
        if self.major > self.end {
            return None;
        }
        let cell = if self.steep {
            (self.major, self.minor)
        } else {
            (self.minor, self.major)
        };
        self.major += 1;
        self.error2 -= self.d_minor2;
        if self.error2 < 0 {
            self.minor += self.step;
            self.error2 += self.d_major2;
        }
        Some(cell)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_cells_are_imageprocs_for_every_pair_of_integer_ends() {
        for (r0, c0) in [(0i64, 0i64), (3, 7), (9, 2)] {
            for r1 in -6..=12 {
                for c1 in -6..=12 {
                    let ours: Vec<(i64, i64)> = segment((r0, c0), (r1, c1)).collect();
                    let theirs: Vec<(i64, i64)> = imageproc::drawing::BresenhamLineIter::new(
                        (c0 as f32, r0 as f32),
                        (c1 as f32, r1 as f32),
                    )
                    .map(|(c, r)| (r as i64, c as i64))
                    .collect();
                    assert_eq!(ours, theirs, "({r0}, {c0}) → ({r1}, {c1})");
                }
            }
        }
    }

    #[test]
    fn both_ends_are_included_and_steps_are_single_cells() {
        let cells: Vec<_> = segment((5, 1), (1, 9)).collect();
        assert!(cells.contains(&(5, 1)) && cells.contains(&(1, 9)));
        assert_eq!(cells.len(), 9);
        for w in cells.windows(2) {
            assert!((w[0].0 - w[1].0).abs() <= 1 && (w[0].1 - w[1].1).abs() <= 1);
        }
    }
}
