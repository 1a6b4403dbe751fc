//! The runtime's binaries from the outside: a missing launch config is named, and the IPC
//! benchmark runs both transports between two processes and prints their ratio. (These
//! tests also make `cargo test --workspace` build the binaries that `tests/` launches.)

use std::process::Command;

#[test]
fn the_supervisor_names_a_config_it_cannot_read() {
    let out = Command::new(env!("CARGO_BIN_EXE_navone-supervisor"))
        .arg("no/such/launch.ron")
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("cannot read no/such/launch.ron"), "{err}");
}

#[test]
fn the_ipc_benchmark_measures_both_transports() {
    let out = Command::new(env!("CARGO_BIN_EXE_navone-ipc-bench"))
        .args(["--n", "200", "--gap-us", "200"])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for row in ["pose", "map"] {
        let line = text
            .lines()
            .find(|l| l.starts_with(row))
            .unwrap_or_else(|| panic!("no {row} row in\n{text}"));
        assert!(line.trim_end().ends_with('×'), "{line}");
    }
}
