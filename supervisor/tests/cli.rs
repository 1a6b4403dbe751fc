//! The supervisor's binary from the outside. (This test also makes `cargo test --workspace`
//! build the binary that `tests/` launches.)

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
