//! The paper's Figure 5 panels for one plan: the path on the RGB map with the goal, the goal
//! probability map and the path probability map (on the model grid).

use crate::planner::Plan;
use image::{Rgb, RgbImage};
use navone_runtime::TopDownMap;

const PANEL: u32 = 384;

fn heat(v: f32) -> Rgb<u8> {
    let v = v.clamp(0.0, 1.0);
    Rgb([
        (255.0 * v.sqrt()) as u8,
        (255.0 * v * v) as u8,
        (80.0 * (1.0 - v)) as u8,
    ])
}

pub fn plan_figure(map: &TopDownMap, plan: &Plan) -> RgbImage {
    let (w, h) = (map.width(), map.height());
    let f = (PANEL as f64 / w as f64).min(PANEL as f64 / h as f64);
    let mut rgb = RgbImage::from_fn(PANEL, PANEL, |x, y| {
        let (sx, sy) = ((x as f64 / f) as u32, (y as f64 / f) as u32);
        if sx < w && sy < h {
            *map.rgb.get_pixel(sx, sy)
        } else {
            Rgb([255, 255, 255])
        }
    });
    let t = map.transform();
    let to_panel = |p: [f64; 3]| {
        let (r, c) = t.world_to_continuous(p[0], p[2]);
        ((c * f) as f32, (r * f) as f32)
    };
    for s in plan.waypoints.windows(2) {
        for d in [-1.0, 0.0, 1.0] {
            let (a, b) = (to_panel(s[0]), to_panel(s[1]));
            imageproc::drawing::draw_line_segment_mut(
                &mut rgb,
                (a.0 + d, a.1),
                (b.0 + d, b.1),
                Rgb([0, 220, 255]),
            );
        }
    }
    let (gx, gy) = to_panel(plan.goal);
    imageproc::drawing::draw_filled_circle_mut(
        &mut rgb,
        (gx as i32, gy as i32),
        6,
        Rgb([230, 20, 20]),
    );
    let grid = |p: &[f32]| {
        let s = PANEL as f64 / plan.width.max(plan.height) as f64;
        RgbImage::from_fn(PANEL, PANEL, |x, y| {
            let (c, r) = ((x as f64 / s) as usize, (y as f64 / s) as usize);
            if c < plan.width && r < plan.height {
                heat(p[r * plan.width + c])
            } else {
                Rgb([0, 0, 0])
            }
        })
    };
    let panels = [rgb, grid(&plan.goal_prob), grid(&plan.path_prob)];
    let mut out = RgbImage::from_pixel(3 * PANEL + 40, PANEL + 20, Rgb([255, 255, 255]));
    for (i, p) in panels.iter().enumerate() {
        image::imageops::replace(&mut out, p, 10 + i as i64 * (PANEL as i64 + 10), 10);
    }
    out
}
