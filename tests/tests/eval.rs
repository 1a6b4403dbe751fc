//! The evaluation harness end to end: a generated dataset, the oracle (which must succeed
//! everywhere: it checks metrics and extractor together) and the blind floor.

use navone_tests::{binary, run_ok, small_dataset};
use std::process::Command;

/// `eval --planner oracle` on `val_unseen` of the dataset in `dir`: its table and report.
fn eval_oracle(dir: &std::path::Path) -> (String, serde_json::Value) {
    let report = dir.join("oracle.json");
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
            .arg(dir)
            .arg("--out")
            .arg(&report),
    );
    let j = serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
    (table, j)
}

#[test]
fn oracle_succeeds_everywhere_and_blind_is_the_floor() {
    let d = tempfile::tempdir().unwrap();
    small_dataset(d.path());
    let (table, j) = eval_oracle(d.path());
    assert!(
        table.contains("paper") && table.contains("geometric"),
        "{table}"
    );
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
    // By house, over a split of two houses.
    let train = d.path().join("blind-train.json");
    let table = run_ok(
        Command::new(binary("navone-planner"))
            .args(["eval", "--split", "train", "--planner", "blind", "--data"])
            .arg(d.path())
            .arg("--out")
            .arg(&train),
    );
    let t = serde_json::from_slice(&std::fs::read(&train).unwrap()).unwrap();
    by_house_is_each_houses_own_score(&t, &table);
}

/// `summary.by_scene` scores each house on its own episodes, and `worst_scene` is the
/// house of the lowest SR (a blind planner's scores differ by house).
fn by_house_is_each_houses_own_score(report: &serde_json::Value, table: &str) {
    let by_scene = report["summary"]["by_scene"].as_object().unwrap();
    let episodes = report["episodes"].as_array().unwrap();
    assert!(by_scene.len() >= 2, "{by_scene:?}");
    let mut lowest = (String::new(), f64::INFINITY);
    for (house, g) in by_scene {
        let own: Vec<&serde_json::Value> = episodes
            .iter()
            .filter(|e| e["scene_id"] == house.as_str())
            .collect();
        let reached = own.iter().filter(|e| e["success"] == true).count();
        assert_eq!(g["episodes"].as_u64(), Some(own.len() as u64), "{house}");
        let sr = g["sr"].as_f64().unwrap();
        assert!(
            (sr - reached as f64 / own.len() as f64).abs() < 1e-9,
            "{house}: {g}"
        );
        if sr < lowest.1 {
            lowest = (house.clone(), sr);
        }
    }
    let worst = &report["summary"]["worst_scene"];
    assert_eq!(
        (worst[0].as_str(), worst[1].as_f64()),
        (Some(lowest.0.as_str()), Some(lowest.1))
    );
    assert!(
        table.contains(&format!("worst house: {}", lowest.0)),
        "{table}"
    );
}

/// A dataset in every instruction style: `eval` scores each style apart, and the styles
/// together are the whole split.
#[test]
fn eval_reports_each_instruction_style_of_a_mixed_dataset() {
    let d = tempfile::tempdir().unwrap();
    run_ok(
        Command::new(binary("navone-sim"))
            .args([
                "generate", "--seed", "5", "--scale", "0.05", "--styles", "mixed", "--out",
            ])
            .arg(d.path()),
    );
    let (table, j) = eval_oracle(d.path());
    let by_style = j["summary"]["by_style"].as_object().unwrap();
    let episodes = j["episodes"].as_array().unwrap();
    let mut styles: Vec<&str> = episodes
        .iter()
        .map(|e| e["style"].as_str().unwrap())
        .collect();
    styles.sort_unstable();
    styles.dedup();
    assert!(styles.len() >= 4 && styles.contains(&"route"), "{styles:?}");
    assert_eq!(
        by_style.keys().map(|k| k.as_str()).collect::<Vec<_>>(),
        styles
    );
    let total: u64 = by_style
        .values()
        .map(|g| g["episodes"].as_u64().unwrap())
        .sum();
    assert_eq!(total as usize, episodes.len());
    for (style, g) in by_style {
        assert_eq!(g["sr"], 1.0, "{style}: {g}");
        assert!(table.contains(style.as_str()), "{table}");
    }
    let goal: u64 = by_style
        .iter()
        .filter(|(s, _)| s.starts_with("goal_"))
        .map(|(_, g)| g["episodes"].as_u64().unwrap())
        .sum();
    assert_eq!(j["summary"]["goal_only"]["episodes"].as_u64(), Some(goal));
}

/// The Table 5 rows: `--noise` adds one row per level; a level outside [0, 1] is refused by
/// name.
#[test]
fn noise_levels_add_rows_and_a_bad_level_is_refused() {
    let table = run_ok(
        Command::new(binary("navone-planner"))
            .args([
                "eval",
                "--planner",
                "navone",
                "--limit",
                "2",
                "--noise",
                "0.1,0.3",
            ])
            .args(["--checkpoint", "models/navone-tiny.safetensors", "--data"])
            .arg(navone_tests::dataset())
            .current_dir(navone_tests::workspace()),
    );
    assert!(
        table.contains("navone+0.1") && table.contains("navone+0.3"),
        "{table}"
    );
    let bad = Command::new(binary("navone-planner"))
        .args([
            "eval",
            "--planner",
            "navone",
            "--noise",
            "0.1,1.5",
            "--data",
        ])
        .arg(navone_tests::dataset())
        .output()
        .unwrap();
    let said = String::from_utf8_lossy(&bad.stderr);
    assert!(
        !bad.status.success() && said.contains("level 1.5 is outside [0, 1]"),
        "{said}"
    );
}
