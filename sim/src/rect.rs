//! Axis-aligned pixel rectangles (rows grow with +Z, columns with +X), the unit that house
//! layouts, rooms and furniture footprints are built from.

use serde::{Deserialize, Serialize};

/// Cells `r0 ≤ row < r1`, `c0 ≤ col < c1`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Rect {
    pub r0: i32,
    pub c0: i32,
    pub r1: i32,
    pub c1: i32,
}

impl Rect {
    pub fn new(r0: i32, c0: i32, r1: i32, c1: i32) -> Self {
        Self { r0, c0, r1, c1 }
    }

    pub fn height(&self) -> i32 {
        self.r1 - self.r0
    }

    pub fn width(&self) -> i32 {
        self.c1 - self.c0
    }

    pub fn area(&self) -> i64 {
        self.height().max(0) as i64 * self.width().max(0) as i64
    }

    pub fn contains(&self, r: i32, c: i32) -> bool {
        r >= self.r0 && r < self.r1 && c >= self.c0 && c < self.c1
    }

    /// The rectangle grown by `m` cells on every side (shrunk for negative `m`).
    pub fn grow(&self, m: i32) -> Rect {
        Rect::new(self.r0 - m, self.c0 - m, self.r1 + m, self.c1 + m)
    }

    pub fn intersects(&self, o: &Rect) -> bool {
        self.r0 < o.r1 && o.r0 < self.r1 && self.c0 < o.c1 && o.c0 < self.c1
    }

    pub fn is_inside(&self, o: &Rect) -> bool {
        self.r0 >= o.r0 && self.c0 >= o.c0 && self.r1 <= o.r1 && self.c1 <= o.c1
    }

    pub fn center(&self) -> (f64, f64) {
        (
            (self.r0 + self.r1) as f64 / 2.0,
            (self.c0 + self.c1) as f64 / 2.0,
        )
    }

    /// Euclidean distance in cells from a point (continuous row, col) to the rectangle.
    pub fn distance_to(&self, r: f64, c: f64) -> f64 {
        let dr = (self.r0 as f64 - r).max(r - self.r1 as f64).max(0.0);
        let dc = (self.c0 as f64 - c).max(c - self.c1 as f64).max(0.0);
        dr.hypot(dc)
    }

    pub fn cells(&self) -> impl Iterator<Item = (i32, i32)> + '_ {
        (self.r0..self.r1).flat_map(move |r| (self.c0..self.c1).map(move |c| (r, c)))
    }
}
