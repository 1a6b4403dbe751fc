//! The evaluation harness end to end: a generated dataset, the oracle (which must succeed
//! everywhere: it checks metrics and extractor together) and the blind floor.

use navone_tests::{binary, run_ok, small_dataset};
use std::process::Command;

#[test]
fn oracle_succeeds_everywhere_and_blind_is_the_floor() {
    let d = tempfile::tempdir().unwrap();
    small_dataset(d.path());
    let report = d.path().join("oracle.json");
    let table = run_ok(
        Command::new(binary("navone-planner"))
            .args([
                "eval",
                "--split",
                "val_unseen",
                "--planner",
                "oracle",
                "--data",
            ])
            .arg(d.path())
            .arg("--out")
            .arg(&report),
    );
    assert!(
        table.contains("paper") && table.contains("geometric"),
        "{table}"
    );
    let j: serde_json::Value = serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
    let s = &j["summary"];
    assert_eq!(s["planner"], "oracle");
    assert_eq!(s["sr"], 1.0, "{s}");
    assert!(s["ne"].as_f64().unwrap() < 0.1);
    assert!(s["plan_ms_median"].as_f64().unwrap() > 0.0);
    let eps = j["episodes"].as_array().unwrap();
    assert_eq!(eps.len() as u64, s["episodes"].as_u64().unwrap());
    assert!(eps
        .iter()
        .all(|e| e["success"] == true && e["path"].as_array().unwrap().len() >= 2));
    assert_eq!(j["other_runs"][0]["summary"]["cost"], "geometric");
    assert_eq!(j["other_runs"][0]["summary"]["sr"], 1.0);

    let blind = d.path().join("blind.json");
    run_ok(
        Command::new(binary("navone-planner"))
            .args([
                "eval",
                "--split",
                "val_unseen",
                "--planner",
                "blind",
                "--cost",
                "geometric",
                "--data",
            ])
            .arg(d.path())
            .arg("--out")
            .arg(&blind),
    );
    let b: serde_json::Value = serde_json::from_slice(&std::fs::read(&blind).unwrap()).unwrap();
    assert!(
        b["summary"]["sr"].as_f64().unwrap() < 0.6,
        "{}",
        b["summary"]
    );
}
