//! The IPC benchmark from the outside: it runs both transports between two processes and
//! prints their ratio.

use std::process::Command;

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
