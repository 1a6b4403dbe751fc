//! The 41 MP3D semantic categories of the paper's Table 6, with a fixed drawing colour and
//! the words an instruction may use for each.

/// Number of semantic classes (ids 0..=40).
pub const NUM_CATEGORIES: usize = 41;
/// Unannotated / background.
pub const VOID: u8 = 0;
/// Walls.
pub const WALL: u8 = 1;
/// The only navigable class: occupancy is free iff the semantic class is floor.
pub const FLOOR: u8 = 2;

/// One MP3D-41 category.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Category {
    pub id: u8,
    /// Name as in the paper's Table 6 (`chest_of_drawers`, `tv_monitor`, …).
    pub name: &'static str,
    /// Colour used when drawing semantic maps.
    pub color: [u8; 3],
    /// Phrases an instruction may use for an object of this category; the first is the
    /// plain one.
    pub spoken: &'static [&'static str],
}

macro_rules! cat {
    ($id:expr, $name:expr, [$r:expr, $g:expr, $b:expr], [$($s:expr),*]) => {
        Category { id: $id, name: $name, color: [$r, $g, $b], spoken: &[$($s),*] }
    };
}

/// The table, indexed by id.
pub const CATEGORIES: [Category; NUM_CATEGORIES] = [
    cat!(0, "void", [0, 0, 0], ["void"]),
    cat!(1, "wall", [120, 120, 120], ["wall"]),
    cat!(2, "floor", [235, 235, 220], ["floor"]),
    cat!(3, "chair", [230, 25, 75], ["chair"]),
    cat!(4, "door", [60, 180, 75], ["door", "doorway"]),
    cat!(5, "table", [255, 225, 25], ["table"]),
    cat!(6, "picture", [0, 130, 200], ["picture", "painting"]),
    cat!(7, "cabinet", [245, 130, 48], ["cabinet", "cupboard"]),
    cat!(8, "cushion", [145, 30, 180], ["cushion", "pillow"]),
    cat!(9, "window", [70, 240, 240], ["window"]),
    cat!(10, "sofa", [240, 50, 230], ["sofa", "couch"]),
    cat!(11, "bed", [210, 245, 60], ["bed"]),
    cat!(12, "curtain", [250, 190, 212], ["curtain", "curtains"]),
    cat!(
        13,
        "chest_of_drawers",
        [0, 128, 128],
        ["chest of drawers", "dresser"]
    ),
    cat!(14, "plant", [34, 139, 34], ["plant", "potted plant"]),
    cat!(15, "sink", [170, 110, 40], ["sink"]),
    cat!(16, "stairs", [255, 250, 200], ["stairs", "staircase"]),
    cat!(17, "ceiling", [128, 0, 0], ["ceiling"]),
    cat!(18, "toilet", [170, 255, 195], ["toilet"]),
    cat!(19, "stool", [128, 128, 0], ["stool"]),
    cat!(20, "towel", [255, 215, 180], ["towel", "towel rack"]),
    cat!(21, "mirror", [0, 0, 128], ["mirror"]),
    cat!(
        22,
        "tv_monitor",
        [95, 95, 200],
        ["tv", "television", "monitor"]
    ),
    cat!(23, "shower", [100, 200, 255], ["shower"]),
    cat!(24, "column", [90, 60, 30], ["column", "pillar"]),
    cat!(25, "bathtub", [180, 240, 255], ["bathtub", "tub"]),
    cat!(26, "counter", [200, 100, 100], ["counter", "countertop"]),
    cat!(27, "fireplace", [220, 60, 20], ["fireplace"]),
    cat!(28, "lighting", [255, 255, 120], ["lamp", "floor lamp"]),
    cat!(29, "beam", [100, 100, 60], ["beam"]),
    cat!(30, "railing", [160, 160, 200], ["railing"]),
    cat!(
        31,
        "shelving",
        [140, 90, 160],
        ["shelves", "bookshelf", "shelving"]
    ),
    cat!(32, "blinds", [200, 200, 150], ["blinds"]),
    cat!(
        33,
        "gym_equipment",
        [50, 50, 200],
        ["exercise machine", "gym equipment"]
    ),
    cat!(34, "seating", [200, 50, 120], ["bench", "seat"]),
    cat!(35, "board_panel", [80, 160, 120], ["board", "whiteboard"]),
    cat!(36, "furniture", [150, 110, 80], ["furniture", "wardrobe"]),
    cat!(
        37,
        "appliances",
        [110, 200, 170],
        ["fridge", "appliance", "refrigerator"]
    ),
    cat!(38, "clothes", [210, 180, 140], ["clothes", "clothes rack"]),
    cat!(39, "objects", [190, 190, 100], ["boxes", "objects"]),
    cat!(40, "misc", [100, 100, 100], ["things", "misc items"]),
];

/// The category with this id, or `None` above 40.
pub fn category(id: u8) -> Option<&'static Category> {
    CATEGORIES.get(id as usize)
}

/// The category with this Table 6 name.
pub fn category_by_name(name: &str) -> Option<&'static Category> {
    CATEGORIES.iter().find(|c| c.name == name)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_six_ids_and_names() {
        for (i, c) in CATEGORIES.iter().enumerate() {
            assert_eq!(c.id as usize, i);
            assert!(!c.spoken.is_empty());
        }
        let expect = [
            (0, "void"),
            (2, "floor"),
            (13, "chest_of_drawers"),
            (14, "plant"),
            (22, "tv_monitor"),
            (27, "fireplace"),
            (28, "lighting"),
            (33, "gym_equipment"),
            (40, "misc"),
        ];
        for (id, name) in expect {
            assert_eq!(category(id).unwrap().name, name);
            assert_eq!(category_by_name(name).unwrap().id, id);
        }
        assert!(category(41).is_none());
    }

    #[test]
    fn colours_are_distinct() {
        for (i, a) in CATEGORIES.iter().enumerate() {
            for b in &CATEGORIES[i + 1..] {
                assert_ne!(a.color, b.color, "{} vs {}", a.name, b.name);
            }
        }
    }
}
