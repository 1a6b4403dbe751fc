//! End-to-end checks of `navone-sim generate / stats / show` on a small generated dataset:
//! what every consumer of the dataset relies on.

use navone_runtime::categories::category;
use navone_runtime::geometry::{wrap_angle, yaw_of_direction};
use navone_runtime::{DatasetLayout, Episode, EpisodeFile, TopDownMap, SPLITS};
use navone_sim::episodes::identifiable;
use navone_sim::grid::line_cells;
use navone_sim::house::House;
use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;
use std::sync::OnceLock;

fn sim() -> Command {
    Command::new(env!("CARGO_BIN_EXE_navone-sim"))
}

/// A route-only dataset: these tests check the route descriptions' own properties (the goal
/// named, turning around first, R2R's length); the styles' tests are in `instruction`.
fn generate(out: &Path, threads: &str) {
    let st = sim()
        .args([
            "generate", "--seed", "11", "--scale", "0.03", "--styles", "route",
        ])
        .arg("--out")
        .arg(out)
        .env("RAYON_NUM_THREADS", threads)
        .output()
        .unwrap();
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
}

/// One dataset shared by the tests of this file.
fn dataset() -> &'static Path {
    static DIR: OnceLock<tempfile::TempDir> = OnceLock::new();
    DIR.get_or_init(|| {
        let d = tempfile::tempdir().unwrap();
        generate(d.path(), "2");
        d
    })
    .path()
}

fn all_files(root: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![root.to_owned()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let rel = p.strip_prefix(root).unwrap().display().to_string();
                out.insert(rel, std::fs::read(&p).unwrap());
            }
        }
    }
    out
}

fn episodes(split: &str) -> Vec<Episode> {
    EpisodeFile::read(&DatasetLayout::new(dataset()).episodes_file(split))
        .unwrap()
        .episodes
}

#[test]
fn same_seed_gives_identical_bytes_whatever_the_thread_count() {
    let other = tempfile::tempdir().unwrap();
    generate(other.path(), "1");
    let (a, b) = (all_files(dataset()), all_files(other.path()));
    assert_eq!(a.keys().collect::<Vec<_>>(), b.keys().collect::<Vec<_>>());
    for (k, v) in &a {
        assert!(
            v == &b[k],
            "{k} differs between two runs with the same seed"
        );
    }
    assert!(a.keys().any(|k| k.ends_with("layout.ron")));
}

#[test]
fn starts_goals_and_paths_lie_on_free_floor() {
    let layout = DatasetLayout::new(dataset());
    for split in SPLITS {
        let eps = episodes(split);
        assert!(!eps.is_empty(), "{split} is empty");
        let mut maps: BTreeMap<String, TopDownMap> = BTreeMap::new();
        for e in &eps {
            let map = maps
                .entry(e.scene_id.clone())
                .or_insert_with(|| TopDownMap::load(&layout.scene_dir(&e.scene_id)).unwrap());
            let t = map.transform();
            let cell = |p: [f64; 3]| t.world_to_pixel(p[0], p[2]);
            assert!(
                map.is_free(cell(e.start_position)),
                "episode {} start",
                e.episode_id
            );
            assert!(
                map.is_free(cell(e.goal_position())),
                "episode {} goal",
                e.episode_id
            );
            assert_eq!(e.reference_path[0], e.start_position);
            assert_eq!(*e.reference_path.last().unwrap(), e.goal_position());
            for w in e.reference_path.windows(2) {
                let step = (w[1][0] - w[0][0]).hypot(w[1][2] - w[0][2]);
                assert!(step <= 1.01 && step > 0.0, "waypoints {step} m apart");
                let (a, b) = (cell(w[0]), cell(w[1]));
                for (r, c) in line_cells((a.row as i32, a.col as i32), (b.row as i32, b.col as i32))
                {
                    let p = navone_runtime::Pixel::new(r as i64, c as i64);
                    assert!(
                        map.is_free(p),
                        "episode {} crosses an obstacle at {p:?}",
                        e.episode_id
                    );
                }
            }
            let len = e.reference_length();
            assert!((3.0..=25.0).contains(&len), "path of {len} m");
            assert!((e.info.geodesic_distance - len).abs() < 1e-3);
        }
    }
}

#[test]
fn instructions_name_the_goal_object_and_turn_around_when_the_path_starts_behind() {
    let layout = DatasetLayout::new(dataset());
    let mut houses: BTreeMap<String, House> = BTreeMap::new();
    let (mut behind, mut ahead) = (0, 0);
    for split in SPLITS {
        for e in episodes(split) {
            let house = houses
                .entry(e.scene_id.clone())
                .or_insert_with(|| House::load_layout(&layout.scene_dir(&e.scene_id)).unwrap());
            let text = e.instruction.instruction_text.to_lowercase();
            let t = house.meta().transform();
            let g = e.goal_position();
            let (gr, gc) = t.world_to_continuous(g[0], g[2]);
            let named = identifiable(house)
                .into_iter()
                .filter(|o| o.rect.distance_to(gr, gc) <= 15.0)
                .any(|o| {
                    let room = house.plan.rooms[o.room].kind;
                    category(o.category)
                        .unwrap()
                        .spoken
                        .iter()
                        .any(|s| text.contains(s))
                        && room.spoken().iter().any(|s| text.contains(s))
                });
            assert!(
                named,
                "episode {}: goal object not named in {text:?}",
                e.episode_id
            );

            // Direction to the first point 1 m along the path, relative to the start yaw.
            let s = e.start_position;
            let p = e
                .reference_path
                .iter()
                .find(|p| (p[0] - s[0]).hypot(p[2] - s[2]) >= 1.0)
                .unwrap_or(e.reference_path.last().unwrap());
            let rel = wrap_angle(
                yaw_of_direction(p[0] - s[0], p[2] - s[2]) - e.start_pose().unwrap().yaw(),
            );
            let starts_around = ["turn around", "do a u-turn", "turn back"]
                .iter()
                .any(|w| text.starts_with(w));
            if rel.abs() > 160f64.to_radians() {
                behind += 1;
                assert!(starts_around, "path starts behind the robot: {text:?}");
            } else if rel.abs() < 30f64.to_radians() {
                ahead += 1;
                assert!(!starts_around, "path starts ahead of the robot: {text:?}");
            }
        }
    }
    assert!(behind > 0 && ahead > 0);
}

#[test]
fn every_split_is_in_vln_ce_format_with_its_ground_truth() {
    use navone_runtime::episode::ground_truth::{GroundTruth, MOVE_FORWARD, STOP};
    let layout = DatasetLayout::new(dataset());
    let mut vocab = None;
    for split in SPLITS {
        let file = EpisodeFile::read(&layout.episodes_file(split)).unwrap();
        // VLN-CE's loader needs the vocabulary; every split shares the train split's.
        let v = file.instruction_vocab.clone().expect("instruction_vocab");
        assert_eq!(&v.word_list[..2], ["<PAD>", "<UNK>"]);
        assert_eq!(v.extra["num_vocab"], v.word_list.len());
        assert_eq!(
            vocab.get_or_insert(v.clone()),
            &v,
            "{split}: another vocabulary"
        );
        let gt = GroundTruth::read(&layout.ground_truth_file(split)).unwrap();
        assert_eq!(gt.0.len(), file.episodes.len(), "{split}");
        for e in &file.episodes {
            let tokens = e.instruction.instruction_tokens.as_ref().unwrap();
            assert_eq!(tokens.len(), 200);
            let words: Vec<&str> = tokens
                .iter()
                .take_while(|&&t| t != 0)
                .map(|&t| v.word_list[t as usize].as_str())
                .collect();
            assert!(!words.is_empty(), "{split} {}: no tokens", e.episode_id);
            if split == "train" {
                assert!(!words.contains(&"<UNK>"), "a train word is missing");
            }
            let g = &gt.0[&e.episode_id.to_string()];
            assert_eq!(g.actions.last(), Some(&STOP));
            let forwards = g.actions.iter().filter(|&&a| a == MOVE_FORWARD).count();
            assert_eq!(
                (g.forward_steps, g.locations.len()),
                (forwards, forwards + 1)
            );
            // The expert ends where the reference path ends, at the goal.
            let (end, last) = (g.locations[forwards], e.reference_path.last().unwrap());
            let off = (end[0] - last[0]).hypot(end[2] - last[2]);
            assert!(off < 0.2, "{split} {}: ends {off:.2} m off", e.episode_id);
        }
    }
}

#[test]
fn unseen_houses_never_appear_in_train() {
    let layout = DatasetLayout::new(dataset());
    let scenes = |split: &str| {
        let mut s: Vec<String> = episodes(split).into_iter().map(|e| e.scene_id).collect();
        s.sort();
        s.dedup();
        s
    };
    let (train, seen, unseen) = (scenes("train"), scenes("val_seen"), scenes("val_unseen"));
    assert!(
        seen.iter().all(|s| train.contains(s)),
        "val_seen uses training houses"
    );
    for u in &unseen {
        assert!(!train.contains(u));
        let sem_u = std::fs::read(layout.scene_dir(u).join("sem.png")).unwrap();
        let plan_u = House::load_layout(&layout.scene_dir(u)).unwrap().plan;
        for t in &train {
            assert_ne!(
                sem_u,
                std::fs::read(layout.scene_dir(t).join("sem.png")).unwrap()
            );
            assert_ne!(
                plan_u,
                House::load_layout(&layout.scene_dir(t)).unwrap().plan
            );
        }
    }
}

#[test]
fn stats_and_show_work_on_the_dataset() {
    let out = sim()
        .args(["stats", "--data"])
        .arg(dataset())
        .output()
        .unwrap();
    assert!(out.status.success());
    let table = String::from_utf8(out.stdout).unwrap();
    let row = |name: &str| -> Vec<f64> {
        let line = table.lines().find(|l| l.starts_with(name)).unwrap();
        line[name.len()..]
            .split_whitespace()
            .map(|v| v.parse().unwrap())
            .collect()
    };
    let lens = row("Path Len. (m)");
    let words = row("Instr. Len.");
    assert_eq!(row("Total Samples"), vec![186.0, 13.0, 30.0]);
    for (l, w) in lens.iter().zip(&words) {
        assert!((6.0..=14.0).contains(l), "mean path {l} m");
        assert!((20.0..=35.0).contains(w), "mean instruction {w} words");
    }

    let png = dataset().join("figure.png");
    let out = sim()
        .args(["show", "--episode", "3", "--split", "val_unseen", "--data"])
        .arg(dataset())
        .arg("--out")
        .arg(&png)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let img = image::open(&png).unwrap().to_rgb8();
    assert!(img.width() > 4 * 300 && img.height() > 360);
    // The star of the goal is drawn in red on the fourth panel.
    assert!(img.pixels().any(|p| p.0 == [220, 20, 20]));
    std::fs::remove_file(&png).unwrap();

    let bad = sim()
        .args(["show", "--episode", "999999", "--data"])
        .arg(dataset())
        .args(["--out", "x.png"])
        .output()
        .unwrap();
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("episode 999999"));
}

#[test]
fn bad_scale_is_refused() {
    let d = tempfile::tempdir().unwrap();
    let out = sim()
        .args(["generate", "--scale", "0", "--out"])
        .arg(d.path())
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--scale 0"));
}
