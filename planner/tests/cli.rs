//! `navone-planner extract` and `eval` as a user runs them.

use navone_planner::prob_map::ProbMap;
use std::path::Path;
use std::process::Command;

fn planner() -> Command {
    Command::new(env!("CARGO_BIN_EXE_navone-planner"))
}

/// A 30×20 room with a wall across columns 0..8 of row 10; goal at (15, 5).
fn write_inputs(dir: &Path) {
    let (w, h) = (30, 20);
    let occ = image::GrayImage::from_fn(w, h, |x, y| {
        image::Luma([if y == 10 && x < 8 { 0 } else { 255 }])
    });
    occ.save(dir.join("occ.png")).unwrap();
    let mut goal = ProbMap::zeros(w as usize, h as usize);
    goal.data[15 * 30 + 5] = 1.0;
    goal.write_png(&dir.join("goal.png")).unwrap();
    ProbMap::zeros(w as usize, h as usize)
        .write_png(&dir.join("path.png"))
        .unwrap();
}

#[test]
fn extract_writes_the_path_json() {
    let d = tempfile::tempdir().unwrap();
    write_inputs(d.path());
    let out = planner()
        .current_dir(d.path())
        .args([
            "extract",
            "--path-prob",
            "path.png",
            "--goal-prob",
            "goal.png",
            "--occ",
            "occ.png",
            "--start",
            "2,3",
            "--cost",
            "geometric",
            "--out",
            "p.json",
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let j: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.path().join("p.json")).unwrap()).unwrap();
    assert_eq!(j["goal"], serde_json::json!([15, 5]));
    assert_eq!(j["path"][0], serde_json::json!([2, 3]));
    assert_eq!(j["goal_snapped"], false);
    assert_eq!(j["obstacle_cells_crossed"], 0);
    // Round the wall end (cheaper than crossing it): the path passes row 10 at column ≥ 8.
    let path = j["path"].as_array().unwrap();
    let crossing = path.iter().find(|p| p[0] == 10).unwrap();
    assert!(crossing[1].as_u64().unwrap() >= 8);
    assert!(j["total_cost"].as_f64().unwrap() > 0.0);
}

#[test]
fn extract_refuses_bad_input_by_name() {
    let d = tempfile::tempdir().unwrap();
    write_inputs(d.path());
    let run = |args: &[&str]| {
        let out = planner().current_dir(d.path()).args(args).output().unwrap();
        assert!(!out.status.success());
        String::from_utf8_lossy(&out.stderr).into_owned()
    };
    let base = [
        "extract",
        "--path-prob",
        "path.png",
        "--goal-prob",
        "goal.png",
        "--occ",
        "occ.png",
        "--out",
        "p.json",
    ];
    let e = run(&[&base[..], &["--start", "2;3"]].concat());
    assert!(e.contains("--start") && e.contains("ROW,COL"), "{e}");
    let e = run(&[&base[..], &["--start", "40,3"]].concat());
    assert!(e.contains("outside"), "{e}");
    ProbMap::zeros(10, 10)
        .write_png(&d.path().join("path.png"))
        .unwrap();
    let e = run(&[&base[..], &["--start", "2,3"]].concat());
    assert!(
        e.contains("path.png is 10×10") && e.contains("occ.png is 30×20"),
        "{e}"
    );
    image::GrayImage::from_pixel(30, 20, image::Luma([128]))
        .save(d.path().join("occ.png"))
        .unwrap();
    let e = run(&[&base[..], &["--start", "2,3"]].concat());
    assert!(e.contains("occ.png") && e.contains("value 128"), "{e}");
    assert!(
        !d.path().join("p.json").exists(),
        "nothing is written on error"
    );
}
