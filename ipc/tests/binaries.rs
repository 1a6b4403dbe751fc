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
    for case in ["pose", "map", "frame", "4MiB"] {
        for transport in ["iceoryx2, WaitSet", "iceoryx2, Listener", "Unix socket"] {
            let line = text
                .lines()
                .find(|l| l.starts_with(case) && l.contains(transport) && l.contains(" µs "))
                .unwrap_or_else(|| panic!("no {case} / {transport} row in\n{text}"));
            assert!(line.trim_end().ends_with('×'), "{line}");
        }
    }
    assert!(
        text.contains("handler"),
        "no breakdown of iceoryx2's parts in\n{text}"
    );
}
