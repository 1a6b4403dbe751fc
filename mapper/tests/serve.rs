//! `navone-mapper serve` refuses a scene folder it cannot load, naming it, before it joins
//! the loop. (This test also makes `cargo test --workspace` build the binary.)

use std::process::Command;

#[test]
fn a_missing_scene_is_named() {
    let out = Command::new(env!("CARGO_BIN_EXE_navone-mapper"))
        .args(["serve", "--scene", "no/such/scene"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("no/such/scene"), "{err}");
}
