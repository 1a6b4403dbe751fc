//! The workspace's layout holds: crates depend on one another only downwards (the ground
//! crate on no other NavOne crate, no node on the supervisor, iceoryx2 through `navone-ipc`
//! alone), and no crate's modules import one another in a circle.

use serde_json::Value;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Each workspace package's name, manifest folder and direct dependencies by name (every
/// kind: normal, build and dev), as `cargo metadata` reads the manifests.
fn packages() -> Vec<(String, PathBuf, BTreeSet<String>)> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = std::process::Command::new(cargo)
        .args([
            "metadata",
            "--format-version",
            "1",
            "--no-deps",
            "--offline",
        ])
        .current_dir(workspace())
        .output()
        .expect("cargo metadata runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let meta: Value = serde_json::from_slice(&out.stdout).unwrap();
    let list = meta["packages"].as_array().unwrap().iter();
    list.map(|p| {
        let manifest = PathBuf::from(p["manifest_path"].as_str().unwrap());
        let deps = p["dependencies"].as_array().unwrap().iter();
        let names = deps
            .map(|d| d["name"].as_str().unwrap().to_owned())
            .collect();
        let dir = manifest.parent().unwrap().to_path_buf();
        (p["name"].as_str().unwrap().to_owned(), dir, names)
    })
    .collect()
}

/// The workspace packages `name` depends on, directly or through other workspace packages.
fn reaches(graph: &BTreeMap<String, BTreeSet<String>>, name: &str) -> BTreeSet<String> {
    let mut seen = BTreeSet::new();
    let mut todo = vec![name.to_owned()];
    while let Some(n) = todo.pop() {
        for d in graph.get(&n).into_iter().flatten() {
            if seen.insert(d.clone()) {
                todo.push(d.clone());
            }
        }
    }
    seen
}

#[test]
fn crates_depend_only_downwards() {
    let packages = packages();
    let graph: BTreeMap<_, _> = packages
        .iter()
        .map(|(n, _, d)| (n.clone(), d.clone()))
        .collect();
    let ground = &graph["navone-runtime"];
    let transports = ["iceoryx2", "mcap", "cdr-encoding", "ros2-client", "zenoh"];
    let wrong: Vec<_> = ground
        .iter()
        .filter(|d| d.starts_with("navone-") || transports.contains(&d.as_str()))
        .collect();
    assert!(wrong.is_empty(), "navone-runtime depends on {wrong:?}");
    for (name, deps) in &graph {
        if name != "navone-ipc" {
            assert!(
                !deps.contains("iceoryx2"),
                "{name} names iceoryx2: only navone-ipc may"
            );
        }
        if name != "navone-tests" && name != "navone-supervisor" {
            assert!(
                !reaches(&graph, name).contains("navone-supervisor"),
                "{name} depends on the supervisor"
            );
        }
    }
    for lower in [
        "navone-rgbd",
        "navone-ipc",
        "navone-recording",
        "navone-frontier",
    ] {
        let up = reaches(&graph, lower);
        let nodes = [
            "navone-planner",
            "navone-mapper",
            "navone-controller",
            "navone-sim",
        ];
        let wrong: Vec<_> = nodes.iter().filter(|n| up.contains(**n)).collect();
        assert!(
            wrong.is_empty(),
            "{lower} depends on the node crates {wrong:?}"
        );
    }
}

/// A module by its path in its crate (`["ipc", "node"]` for `src/ipc/node.rs`), and its file.
fn modules(src: &Path) -> BTreeMap<Vec<String>, PathBuf> {
    let mut out = BTreeMap::new();
    let mut todo = vec![src.to_path_buf()];
    while let Some(dir) = todo.pop() {
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            let rel = path.strip_prefix(src).unwrap();
            if path.is_dir() {
                if rel != Path::new("bin") {
                    todo.push(path);
                }
                continue;
            }
            if path.extension().is_none_or(|e| e != "rs") {
                continue;
            }
            let mut parts: Vec<String> = rel
                .with_extension("")
                .iter()
                .map(|p| p.to_string_lossy().into_owned())
                .collect();
            let last = parts.last().unwrap().as_str();
            if last == "mod" || (parts.len() == 1 && (last == "lib" || last == "main")) {
                parts.pop();
            }
            if !parts.last().is_some_and(|p| p == "tests" || p == "testing") {
                out.insert(parts, path);
            }
        }
    }
    out
}

/// The code of a file without comments and without its test module at the end.
fn code_of(text: &str) -> String {
    let text = text.split("#[cfg(test)]\nmod tests").next().unwrap();
    let lines = text.lines().map(|l| l.split("//").next().unwrap());
    lines.collect::<Vec<_>>().join("\n")
}

/// The paths that `crate::` and `super::` references in `code` name, each resolved against
/// module `at` to a path from the crate root (`crate::{a, b::c}` gives two).
fn references(code: &str, at: &[String]) -> Vec<Vec<String>> {
    let mut out = Vec::new();
    let bytes = code.as_bytes();
    let word = |i: usize| i > 0 && (bytes[i - 1].is_ascii_alphanumeric() || bytes[i - 1] == b'_');
    for (i, _) in code
        .match_indices("crate::")
        .chain(code.match_indices("super::"))
    {
        if word(i) || (i >= 7 && code.get(i - 7..i) == Some("super::")) {
            continue;
        }
        let mut base: Vec<String> = Vec::new();
        let mut rest = &code[i..];
        if rest.starts_with("crate::") {
            rest = &rest[7..];
        } else {
            base = at[..at.len().saturating_sub(1)].to_vec();
            rest = &rest[7..];
            while let Some(r) = rest.strip_prefix("super::") {
                base.pop();
                rest = r;
            }
        }
        expand(rest, base, &mut out);
    }
    out
}

/// Reads a path (`a::b`, `a::{b, c::d}`, `{a, b}`) from the start of `text` onto `base`.
fn expand(text: &str, mut base: Vec<String>, out: &mut Vec<Vec<String>>) {
    let mut rest = text;
    loop {
        if let Some(group) = rest.strip_prefix('{') {
            let mut depth = 1;
            let end = group
                .char_indices()
                .find(|&(_, c)| {
                    depth += match c {
                        '{' => 1,
                        '}' => -1,
                        _ => 0,
                    };
                    depth == 0
                })
                .map_or(group.len(), |(j, _)| j);
            for item in split_top(&group[..end]) {
                expand(item.trim(), base.clone(), out);
            }
            return;
        }
        let len = rest
            .find(|c: char| !(c.is_alphanumeric() || c == '_'))
            .unwrap_or(rest.len());
        if len == 0 {
            break;
        }
        base.push(rest[..len].to_owned());
        match rest[len..].strip_prefix("::") {
            Some(r) => rest = r,
            None => break,
        }
    }
    out.push(base);
}

/// `a, b::{c, d}, e` split at its top-level commas.
fn split_top(text: &str) -> Vec<&str> {
    let (mut parts, mut depth, mut from) = (Vec::new(), 0, 0);
    for (j, c) in text.char_indices() {
        match c {
            '{' => depth += 1,
            '}' => depth -= 1,
            ',' if depth == 0 => {
                parts.push(&text[from..j]);
                from = j + 1;
            }
            _ => {}
        }
    }
    parts.push(&text[from..]);
    parts
}

/// Sibling modules that use one another, at every level: a reference from `a::x` to
/// `b::y` is an edge `a → b`; one between a module and its own parent or child is none.
fn sibling_edges(mods: &BTreeMap<Vec<String>, PathBuf>) -> BTreeSet<(Vec<String>, Vec<String>)> {
    let mut edges = BTreeSet::new();
    for (m, file) in mods {
        let code = code_of(&std::fs::read_to_string(file).unwrap());
        for path in references(&code, m) {
            let Some(target) = (0..=path.len())
                .rev()
                .map(|k| &path[..k])
                .find(|p| mods.contains_key(*p))
            else {
                continue;
            };
            let common = m.iter().zip(target).take_while(|(a, b)| a == b).count();
            if common < m.len() && common < target.len() {
                edges.insert((m[..=common].to_vec(), target[..=common].to_vec()));
            }
        }
    }
    edges
}

/// A circle in `edges`, as the modules along it, if there is one.
fn circle(edges: &BTreeSet<(Vec<String>, Vec<String>)>) -> Option<Vec<Vec<String>>> {
    let mut next: BTreeMap<&Vec<String>, Vec<&Vec<String>>> = BTreeMap::new();
    for (a, b) in edges {
        next.entry(a).or_default().push(b);
    }
    let mut done = BTreeSet::new();
    for start in next.keys() {
        let mut path = vec![*start];
        let mut stack = vec![(*start, 0usize)];
        while let Some((node, k)) = stack.pop() {
            let outs = next.get(node).map_or(&[][..], |v| &v[..]);
            if k == outs.len() {
                done.insert(node);
                path.pop();
                continue;
            }
            stack.push((node, k + 1));
            let to = outs[k];
            if let Some(at) = path.iter().position(|p| *p == to) {
                return Some(path[at..].iter().map(|p| (*p).clone()).collect());
            }
            if !done.contains(to) {
                path.push(to);
                stack.push((to, 0));
            }
        }
    }
    None
}

#[test]
fn no_crate_imports_its_own_modules_in_a_circle() {
    let (mut checked, mut circles) = (0, Vec::<String>::new());
    for (name, dir, _) in packages() {
        let src = dir.join("src");
        if !src.is_dir() {
            continue;
        }
        let mods = modules(&src);
        let edges = sibling_edges(&mods);
        checked += edges.len();
        if let Some(c) = circle(&edges) {
            let names: Vec<_> = c.iter().map(|m| m.join("::")).collect();
            circles.push(format!("{name}: {}", names.join(" → ")));
        }
    }
    let all = circles.join("\n");
    assert!(
        all.is_empty(),
        "modules that import one another in a circle:\n{all}"
    );
    assert!(checked > 50, "only {checked} imports between modules found");
}

#[test]
fn the_reference_reader_finds_circles() {
    let m = |s: &str| s.split("::").map(str::to_owned).collect::<Vec<_>>();
    let at = m("ipc::node");
    let refs = references(
        "use super::worker::Health;\nuse crate::{map::X, ipc::{bus::B}};",
        &at,
    );
    assert_eq!(
        refs,
        vec![m("map::X"), m("ipc::bus::B"), m("ipc::worker::Health")]
    );
    let edges: BTreeSet<_> = [(m("a"), m("b")), (m("b"), m("c")), (m("c"), m("a"))].into();
    assert_eq!(circle(&edges).map(|c| c.len()), Some(3));
    let edges: BTreeSet<_> = [(m("a"), m("b")), (m("b"), m("c")), (m("a"), m("c"))].into();
    assert_eq!(circle(&edges), None);
}
