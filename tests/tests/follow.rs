//! `navone-controller follow` on a generated dataset: the DWA controller drives the robot to
//! the goal of every reference path without touching anything.

use navone_tests::{binary, run_ok, small_dataset};
use std::process::Command;

#[test]
fn dwa_follows_reference_paths_without_collisions() {
    let d = tempfile::tempdir().unwrap();
    small_dataset(d.path());
    let report = d.path().join("follow.json");
    let png = d.path().join("follow.png");
    let config = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/controller.ron");
    run_ok(
        Command::new(binary("navone-controller"))
            .args(["follow", "--split", "val_unseen", "--n", "60", "--data"])
            .arg(d.path())
            .arg("--config")
            .arg(&config)
            .arg("--out")
            .arg(&report)
            .arg("--png")
            .arg(&png),
    );
    let j: serde_json::Value = serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
    let s = &j["summary"];
    assert!(s["success_rate"].as_f64().unwrap() >= 0.98, "{s}");
    assert_eq!(s["collisions"], 0, "{s}");
    assert!(s["median_time_ratio"].as_f64().unwrap() <= 1.5, "{s}");
    assert!(image::open(&png).is_ok());
}
