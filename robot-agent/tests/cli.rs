//! The robot-agent binary refuses bad arguments clearly instead of starting.

use std::process::Command;

#[test]
fn robot_id_outside_the_team_is_an_error() {
    let out = Command::new(env!("CARGO_BIN_EXE_robot-agent"))
        .args([
            "--robot-id",
            "5",
            "--robots",
            "3",
            "--prefix",
            "seal_cli_t_",
            "--root",
            "/tmp/seal-cli-test/",
        ])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("outside the team"));
}

#[test]
fn known_start_mode_needs_the_starts() {
    let out = Command::new(env!("CARGO_BIN_EXE_robot-agent"))
        .args([
            "--robot-id",
            "0",
            "--robots",
            "1",
            "--prefix",
            "seal_cli_t_",
            "--root",
            "/tmp/seal-cli-test/",
            "--localization",
            "known-start",
        ])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--known-starts"));
}
