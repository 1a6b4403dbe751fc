//! Colours drawn at random: a colour varied, one of a list, and an object's colour from the
//! materials objects of its category are made of. The furnishing colours each object it
//! places; the painter draws the walls' and floors' from the same helpers.

use rand::Rng;

/// `c` scaled by a random gain within `amount` and shifted a little per channel.
pub fn jitter(rng: &mut impl Rng, c: [u8; 3], amount: f32) -> [u8; 3] {
    let k = 1.0 + rng.random_range(-amount..amount);
    c.map(|v| ((v as f32 * k) + rng.random_range(-8.0..8.0)).clamp(0.0, 255.0) as u8)
}

/// One of `items` at random.
pub fn pick<T: Copy>(rng: &mut impl Rng, items: &[T]) -> T {
    items[rng.random_range(0..items.len())]
}

/// A colour for one object of category `cat`, drawn from materials such objects are made of.
pub fn object_color(rng: &mut impl Rng, cat: u8) -> [u8; 3] {
    const WOOD: &[[u8; 3]] = &[
        [120, 80, 50],
        [160, 115, 70],
        [90, 60, 40],
        [190, 150, 105],
        [70, 50, 35],
    ];
    const FABRIC: &[[u8; 3]] = &[
        [110, 120, 140],
        [150, 60, 60],
        [70, 100, 80],
        [180, 170, 150],
        [60, 60, 70],
        [200, 180, 120],
    ];
    const LINEN: &[[u8; 3]] = &[
        [230, 230, 225],
        [200, 210, 230],
        [220, 200, 190],
        [180, 200, 180],
    ];
    const CERAMIC: &[[u8; 3]] = &[[240, 240, 238], [225, 228, 232], [235, 232, 220]];
    const METAL: &[[u8; 3]] = &[
        [190, 192, 195],
        [60, 62, 66],
        [230, 230, 230],
        [150, 150, 155],
    ];
    const GREEN: &[[u8; 3]] = &[[50, 110, 50], [70, 130, 60], [40, 90, 45]];
    const STONE: &[[u8; 3]] = &[[140, 130, 120], [90, 85, 80], [170, 160, 150]];
    let base = match cat {
        10 | 34 | 8 => pick(rng, FABRIC),
        11 | 38 | 12 | 20 => pick(rng, LINEN),
        18 | 15 | 25 | 23 => pick(rng, CERAMIC),
        37 | 22 | 33 | 28 | 21 => pick(rng, METAL),
        14 => pick(rng, GREEN),
        27 | 24 | 26 => pick(rng, STONE),
        _ => pick(rng, WOOD),
    };
    jitter(rng, base, 0.12)
}
