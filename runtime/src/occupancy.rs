//! The three states of a map cell's occupancy and their byte values, the same in `occ.png`,
//! the map message and every reader: free, obstacle, and unknown (no sensor has observed the
//! cell yet: a live map's unexplored space). Unknown is 205, the value ROS `map_server`'s
//! trinary PGM gives it (whose free is 254), so an `occ.png` read as a ROS map means the
//! same. What a path may do with unknown space depends on the task ([`UnknownCells`]).

/// Occupancy value of a free (navigable) cell.
pub const OCC_FREE: u8 = 255;
/// Occupancy value of an obstacle cell.
pub const OCC_OBSTACLE: u8 = 0;
/// Occupancy value of a cell nothing has observed.
pub const OCC_UNKNOWN: u8 = 205;

/// A cell's occupancy.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Occupancy {
    Free,
    Obstacle,
    Unknown,
}

impl Occupancy {
    /// The state of a byte value; `None` for any other value.
    pub fn from_value(v: u8) -> Option<Self> {
        match v {
            OCC_FREE => Some(Self::Free),
            OCC_OBSTACLE => Some(Self::Obstacle),
            OCC_UNKNOWN => Some(Self::Unknown),
            _ => None,
        }
    }

    pub fn value(self) -> u8 {
        match self {
            Self::Free => OCC_FREE,
            Self::Obstacle => OCC_OBSTACLE,
            Self::Unknown => OCC_UNKNOWN,
        }
    }
}

/// What a path search does with unknown cells.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum UnknownCells {
    /// Navigating: only cells observed to be free carry a path.
    Lethal,
    /// Exploring: paths may cross space not seen yet (the controller still drives only
    /// into cells observed to be free).
    Traversable,
}

/// The cells a path may cross, 255 where it may and 0 where it may not (the path
/// extractor's input), from an occupancy layer.
pub fn traversable(occ: &[u8], unknown: UnknownCells) -> Vec<u8> {
    let unknown_ok = unknown == UnknownCells::Traversable;
    occ.iter()
        .map(|&v| {
            let ok = v == OCC_FREE || (unknown_ok && v == OCC_UNKNOWN);
            if ok {
                255
            } else {
                0
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_three_states_round_trip_and_other_values_are_none() {
        for s in [Occupancy::Free, Occupancy::Obstacle, Occupancy::Unknown] {
            assert_eq!(Occupancy::from_value(s.value()), Some(s));
        }
        assert_eq!(Occupancy::from_value(254), None);
        assert_eq!(Occupancy::from_value(128), None);
    }

    #[test]
    fn unknown_space_carries_a_path_only_when_exploring() {
        let occ = [OCC_FREE, OCC_UNKNOWN, OCC_OBSTACLE];
        assert_eq!(traversable(&occ, UnknownCells::Lethal), [255, 0, 0]);
        assert_eq!(traversable(&occ, UnknownCells::Traversable), [255, 255, 0]);
    }
}
