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

#[test]
fn embed_prints_a_unit_vector_and_plan_draws_figure_five() {
    let out = planner()
        .args(["embed", "--text", "Stop by the fridge."])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Vec<f64> = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v.len(), 384);
    assert!((v.iter().map(|x| x * x).sum::<f64>() - 1.0).abs() < 1e-4);

    let d = tempfile::tempdir().unwrap();
    let ckpt = d.path().join("tiny.safetensors");
    let config = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/model/tiny.ron");
    let st = planner()
        .args(["init", "--model"])
        .arg(&config)
        .arg("--out")
        .arg(&ckpt)
        .output()
        .unwrap();
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    // A 6 m × 6 m room scene.
    let scene = d.path().join("scene");
    let sem = image::GrayImage::from_fn(120, 120, |x, y| {
        image::Luma([if x < 2 || y < 2 || x > 117 || y > 117 {
            1
        } else {
            2
        }])
    });
    let occ = navone_runtime::TopDownMap::occupancy_from_semantics(&sem);
    let rgb = image::RgbImage::from_pixel(120, 120, image::Rgb([90, 90, 90]));
    let meta = navone_runtime::MapMeta {
        meters_per_pixel: 0.05,
        origin_x: -3.0,
        origin_z: -3.0,
        width: 120,
        height: 120,
        floor_y: 0.0,
    };
    navone_runtime::TopDownMap::new(meta, rgb, sem, occ)
        .unwrap()
        .save(&scene)
        .unwrap();
    let st = planner()
        .current_dir(d.path())
        .args([
            "plan",
            "--scene",
            "scene",
            "--instruction",
            "Go to the far corner.",
            "--start",
            "-2,-2,0.5",
            "--checkpoint",
            "tiny.safetensors",
            "--out",
            "plan.json",
            "--png",
            "plan.png",
        ])
        .output()
        .unwrap();
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    let j: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.path().join("plan.json")).unwrap()).unwrap();
    assert_eq!(j["waypoints"][0], serde_json::json!([-2.0, 0.0, -2.0]));
    assert!(j["times_ms"]["network_ms"].as_f64().unwrap() > 0.0);
    assert!(image::open(d.path().join("plan.png")).unwrap().width() > 1000);
    let bad = planner()
        .current_dir(d.path())
        .args([
            "plan",
            "--scene",
            "scene",
            "--instruction",
            "x",
            "--start",
            "1,2",
            "--checkpoint",
            "tiny.safetensors",
            "--out",
            "p.json",
        ])
        .output()
        .unwrap();
    assert!(!bad.status.success() && String::from_utf8_lossy(&bad.stderr).contains("X,Z,YAW"));
}
