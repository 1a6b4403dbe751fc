//! Room kinds of the synthetic houses, with the words instructions use for them.

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum RoomKind {
    LivingRoom,
    Kitchen,
    Bedroom,
    Bathroom,
    DiningRoom,
    Hallway,
    Office,
    Closet,
    LaundryRoom,
    Entryway,
    Gym,
    FamilyRoom,
}

impl RoomKind {
    pub const ALL: [RoomKind; 12] = [
        RoomKind::LivingRoom,
        RoomKind::Kitchen,
        RoomKind::Bedroom,
        RoomKind::Bathroom,
        RoomKind::DiningRoom,
        RoomKind::Hallway,
        RoomKind::Office,
        RoomKind::Closet,
        RoomKind::LaundryRoom,
        RoomKind::Entryway,
        RoomKind::Gym,
        RoomKind::FamilyRoom,
    ];

    /// Names an instruction may use; the first is the plain one.
    pub fn spoken(self) -> &'static [&'static str] {
        match self {
            RoomKind::LivingRoom => &["living room", "lounge"],
            RoomKind::Kitchen => &["kitchen"],
            RoomKind::Bedroom => &["bedroom"],
            RoomKind::Bathroom => &["bathroom", "washroom"],
            RoomKind::DiningRoom => &["dining room"],
            RoomKind::Hallway => &["hallway", "hall", "corridor"],
            RoomKind::Office => &["office", "study"],
            RoomKind::Closet => &["closet", "walk-in closet"],
            RoomKind::LaundryRoom => &["laundry room", "utility room"],
            RoomKind::Entryway => &["entryway", "foyer"],
            RoomKind::Gym => &["gym", "exercise room"],
            RoomKind::FamilyRoom => &["family room", "den"],
        }
    }

    pub fn name(self) -> &'static str {
        self.spoken()[0]
    }
}
