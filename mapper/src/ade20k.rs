//! ADE20K-150 → MP3D-41: what a segmenter trained on ADE20K (Mask2Former, as the paper's
//! Stage 2) predicts, re-mapped to the vocabulary NavOne is trained on. Indices are the
//! 0-based SceneParse150 class indices. Indoor objects map to their MP3D category; rugs
//! are floor (as in MP3D's own annotation); sky and landscape seen through windows are
//! void; outdoor ground, vehicles and other things a house does not hold are `misc`, so
//! that a mislabelled pixel is never taken for free floor.

use navone_runtime::VOID;

/// `(ADE20K name, MP3D-41 id)`, indexed by the ADE20K class index.
pub const ADE20K_TO_MP3D: [(&str, u8); 150] = [
    ("wall", 1),
    ("building", 1),
    ("sky", 0),
    ("floor", 2),
    ("tree", 14),
    ("ceiling", 17),
    ("road", 40),
    ("bed", 11),
    ("windowpane", 9),
    ("grass", 40),
    ("cabinet", 7),
    ("sidewalk", 40),
    ("person", 40),
    ("earth", 40),
    ("door", 4),
    ("table", 5),
    ("mountain", 0),
    ("plant", 14),
    ("curtain", 12),
    ("chair", 3),
    ("car", 40),
    ("water", 40),
    ("painting", 6),
    ("sofa", 10),
    ("shelf", 31),
    ("house", 1),
    ("sea", 0),
    ("mirror", 21),
    ("rug", 2),
    ("field", 40),
    ("armchair", 3),
    ("seat", 34),
    ("fence", 30),
    ("desk", 5),
    ("rock", 40),
    ("wardrobe", 7),
    ("lamp", 28),
    ("bathtub", 25),
    ("railing", 30),
    ("cushion", 8),
    ("base", 36),
    ("box", 39),
    ("column", 24),
    ("signboard", 35),
    ("chest of drawers", 13),
    ("counter", 26),
    ("sand", 40),
    ("sink", 15),
    ("skyscraper", 1),
    ("fireplace", 27),
    ("refrigerator", 37),
    ("grandstand", 34),
    ("path", 40),
    ("stairs", 16),
    ("runway", 40),
    ("case", 7),
    ("pool table", 5),
    ("pillow", 8),
    ("screen door", 4),
    ("stairway", 16),
    ("river", 40),
    ("bridge", 40),
    ("bookcase", 31),
    ("blind", 32),
    ("coffee table", 5),
    ("toilet", 18),
    ("flower", 14),
    ("book", 39),
    ("hill", 0),
    ("bench", 34),
    ("countertop", 26),
    ("stove", 37),
    ("palm", 14),
    ("kitchen island", 26),
    ("computer", 39),
    ("swivel chair", 3),
    ("boat", 40),
    ("bar", 26),
    ("arcade machine", 37),
    ("hovel", 40),
    ("bus", 40),
    ("towel", 20),
    ("light", 28),
    ("truck", 40),
    ("tower", 40),
    ("chandelier", 28),
    ("awning", 40),
    ("streetlight", 28),
    ("booth", 36),
    ("television receiver", 22),
    ("airplane", 40),
    ("dirt track", 40),
    ("apparel", 38),
    ("pole", 24),
    ("land", 40),
    ("bannister", 30),
    ("escalator", 16),
    ("ottoman", 19),
    ("bottle", 39),
    ("buffet", 7),
    ("poster", 6),
    ("stage", 40),
    ("van", 40),
    ("ship", 40),
    ("fountain", 40),
    ("conveyer belt", 40),
    ("canopy", 40),
    ("washer", 37),
    ("plaything", 39),
    ("swimming pool", 40),
    ("stool", 19),
    ("barrel", 39),
    ("basket", 39),
    ("waterfall", 40),
    ("tent", 40),
    ("bag", 39),
    ("minibike", 40),
    ("cradle", 11),
    ("oven", 37),
    ("ball", 39),
    ("food", 39),
    ("step", 16),
    ("tank", 40),
    ("trade name", 35),
    ("microwave", 37),
    ("pot", 14),
    ("animal", 40),
    ("bicycle", 40),
    ("lake", 40),
    ("dishwasher", 37),
    ("screen", 22),
    ("blanket", 39),
    ("sculpture", 39),
    ("hood", 37),
    ("sconce", 28),
    ("vase", 39),
    ("traffic light", 40),
    ("tray", 39),
    ("ashcan", 39),
    ("fan", 37),
    ("pier", 40),
    ("crt screen", 22),
    ("plate", 39),
    ("monitor", 22),
    ("bulletin board", 35),
    ("shower", 23),
    ("radiator", 37),
    ("glass", 39),
    ("clock", 39),
    ("flag", 39),
];

/// The MP3D-41 id of an ADE20K class index; indices outside the 150 classes (such as 255,
/// "ignore") are void.
pub fn ade20k_to_mp3d(index: u8) -> u8 {
    ADE20K_TO_MP3D
        .get(index as usize)
        .map_or(VOID, |&(_, id)| id)
}

/// The table as a lookup for whole label images.
pub fn lookup() -> [u8; 256] {
    std::array::from_fn(|i| ade20k_to_mp3d(i as u8))
}

#[cfg(test)]
mod tests {
    use super::*;
    use navone_runtime::categories::category;
    use navone_runtime::{FLOOR, NUM_CATEGORIES, WALL};

    #[test]
    fn every_ade20k_class_maps_to_a_valid_mp3d_category() {
        let mut names: Vec<&str> = ADE20K_TO_MP3D.iter().map(|(n, _)| *n).collect();
        names.sort();
        names.dedup();
        assert_eq!(names.len(), 150, "150 distinct ADE20K classes");
        for (name, id) in ADE20K_TO_MP3D {
            assert!((id as usize) < NUM_CATEGORIES, "{name} → {id}");
        }
        // Anchors of SceneParse150's order and of the mapping.
        assert_eq!(ade20k_to_mp3d(0), WALL);
        assert_eq!(ade20k_to_mp3d(3), FLOOR);
        assert_eq!(ade20k_to_mp3d(28), FLOOR, "rug is floor");
        assert_eq!(category(ade20k_to_mp3d(5)).unwrap().name, "ceiling");
        assert_eq!(category(ade20k_to_mp3d(65)).unwrap().name, "toilet");
        assert_eq!(ADE20K_TO_MP3D[149].0, "flag");
        assert_eq!(ade20k_to_mp3d(255), navone_runtime::VOID);
        // Only floor-like classes become free floor.
        let free: Vec<&str> = ADE20K_TO_MP3D
            .iter()
            .filter(|(_, id)| *id == FLOOR)
            .map(|(n, _)| *n)
            .collect();
        assert_eq!(free, ["floor", "rug"]);
    }
}
