//! The bridge binary as a user starts it: a bad config or domain is refused before anything
//! joins DDS, with the file, field or variable and what was expected, and the configuration
//! exit code.

use std::process::Command;

fn bridge() -> Command {
    Command::new(env!("CARGO_BIN_EXE_navone-ros2"))
}

#[test]
fn a_bad_config_or_domain_is_refused_with_what_was_expected() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("bad.ron");
    std::fs::write(&cfg, "(topics: (odom: \"odom topic\"))").unwrap();
    let o = bridge()
        .args(["serve", "--config"])
        .arg(&cfg)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(78), "{err}");
    assert!(
        err.contains("bad.ron") && err.contains("topics.odom"),
        "{err}"
    );

    let shipped = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/ros2.ron");
    let o = bridge()
        .args(["serve", "--config"])
        .arg(&shipped)
        .env("ROS_DOMAIN_ID", "300")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(78), "{err}");
    assert!(
        err.contains("ROS_DOMAIN_ID") && err.contains("0 to 232"),
        "{err}"
    );
}
