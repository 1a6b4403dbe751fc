//! `navone-sim show`: the four panels of the paper's Figure 2 for one episode (RGB,
//! occupancy, colour-coded semantics, the reference path with the start as a circle and the
//! goal as a star) with the instruction written underneath.

use image::{Rgb, RgbImage};
use imageproc::drawing::{draw_filled_circle_mut, draw_line_segment_mut, draw_polygon_mut};
use imageproc::point::Point;
use navone_runtime::categories::CATEGORIES;
use navone_runtime::{Episode, TopDownMap};

const PANEL: u32 = 360;
const GAP: u32 = 12;
const TITLE_H: u32 = 28;
const SCALE: u32 = 2;
const GLYPH: u32 = 8 * SCALE;

/// Writes `text` with the 8×8 bitmap font at twice its size.
pub fn draw_text(img: &mut RgbImage, x: u32, y: u32, text: &str, color: Rgb<u8>) {
    use font8x8::UnicodeFonts;
    for (i, ch) in text.chars().enumerate() {
        let Some(glyph) = font8x8::BASIC_FONTS.get(ch) else {
            continue;
        };
        for (row, bits) in glyph.iter().enumerate() {
            for col in 0..8 {
                if bits & (1 << col) == 0 {
                    continue;
                }
                for dy in 0..SCALE {
                    for dx in 0..SCALE {
                        let px = x + i as u32 * GLYPH + col * SCALE + dx;
                        let py = y + row as u32 * SCALE + dy;
                        if px < img.width() && py < img.height() {
                            img.put_pixel(px, py, color);
                        }
                    }
                }
            }
        }
    }
}

/// Greedy word wrap to at most `width` characters a line.
fn wrap(text: &str, width: usize) -> Vec<String> {
    let mut lines = vec![String::new()];
    for word in text.split_whitespace() {
        let line = lines.last_mut().expect("never empty");
        if !line.is_empty() && line.len() + 1 + word.len() > width {
            lines.push(word.to_owned());
        } else {
            if !line.is_empty() {
                line.push(' ');
            }
            line.push_str(word);
        }
    }
    lines
}

/// Renders the figure for one episode on its map.
pub fn figure(map: &TopDownMap, episode: &Episode) -> RgbImage {
    let (w, h) = (map.width(), map.height());
    let f = (PANEL as f64 / w as f64).min(PANEL as f64 / h as f64);
    let layer = |pixel: &dyn Fn(u32, u32) -> Rgb<u8>| {
        RgbImage::from_fn(PANEL, PANEL, |x, y| {
            let (sx, sy) = ((x as f64 / f) as u32, (y as f64 / f) as u32);
            if sx < w && sy < h {
                pixel(sx, sy)
            } else {
                Rgb([255, 255, 255])
            }
        })
    };
    let rgb = layer(&|x, y| *map.rgb.get_pixel(x, y));
    let occ = layer(&|x, y| {
        let v = map.occ.get_pixel(x, y).0[0];
        Rgb([v, v, v])
    });
    let sem = layer(&|x, y| Rgb(CATEGORIES[map.sem.get_pixel(x, y).0[0] as usize].color));
    let mut path = layer(&|x, y| {
        let v = map.occ.get_pixel(x, y).0[0];
        let p = map.rgb.get_pixel(x, y).0;
        // A faded RGB map on the occupancy layer.
        Rgb(p.map(|c| ((c as u32 + 2 * v as u32) / 3) as u8))
    });
    let t = map.transform();
    let to_panel = |p: [f64; 3]| {
        let (r, c) = t.world_to_continuous(p[0], p[2]);
        ((c * f) as f32, (r * f) as f32)
    };
    let pts: Vec<(f32, f32)> = episode
        .reference_path
        .iter()
        .map(|&p| to_panel(p))
        .collect();
    for seg in pts.windows(2) {
        for (dx, dy) in [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0)] {
            draw_line_segment_mut(
                &mut path,
                (seg[0].0 + dx, seg[0].1 + dy),
                (seg[1].0 + dx, seg[1].1 + dy),
                Rgb([255, 110, 0]),
            );
        }
    }
    let (sx, sy) = to_panel(episode.start_position);
    draw_filled_circle_mut(&mut path, (sx as i32, sy as i32), 7, Rgb([30, 80, 230]));
    let (gx, gy) = to_panel(episode.goal_position());
    let star: Vec<Point<i32>> = (0..10)
        .map(|k| {
            let a = std::f64::consts::PI * k as f64 / 5.0 - std::f64::consts::FRAC_PI_2;
            let r = if k % 2 == 0 { 11.0 } else { 4.5 };
            Point::new(
                gx as i32 + (r * a.cos()).round() as i32,
                gy as i32 + (r * a.sin()).round() as i32,
            )
        })
        .collect();
    draw_polygon_mut(&mut path, &star, Rgb([220, 20, 20]));

    let total_w = 4 * PANEL + 5 * GAP;
    let lines = wrap(
        &episode.instruction.instruction_text,
        ((total_w - 2 * GAP) / GLYPH) as usize,
    );
    let text_h = lines.len() as u32 * (GLYPH + 6) + GAP;
    let mut out = RgbImage::from_pixel(
        total_w,
        TITLE_H + PANEL + GAP + text_h + GAP,
        Rgb([255, 255, 255]),
    );
    let titles = ["RGB", "Occupancy", "Semantic", "Reference path"];
    for (i, (panel, title)) in [rgb, occ, sem, path].iter().zip(titles).enumerate() {
        let x0 = GAP + i as u32 * (PANEL + GAP);
        draw_text(&mut out, x0, 6, title, Rgb([0, 0, 0]));
        image::imageops::replace(&mut out, panel, x0 as i64, TITLE_H as i64);
    }
    for (k, line) in lines.iter().enumerate() {
        let y = TITLE_H + PANEL + GAP + k as u32 * (GLYPH + 6);
        draw_text(&mut out, GAP, y, line, Rgb([20, 20, 20]));
    }
    out
}
