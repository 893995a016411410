//! The orchestrator binary refuses bad input before it spawns anything.

#![allow(clippy::unwrap_used)] // test and bench code may unwrap

use std::process::Command;

#[test]
fn unknown_world_lists_the_built_ins() {
    let out = Command::new(env!("CARGO_BIN_EXE_orchestrator"))
        .args(["up", "--world", "atlantis", "--quiet"])
        .env(
            "SEAL_STATE_DIR",
            std::env::temp_dir().join("seal-cli-test-state"),
        )
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("atlantis") && err.contains("bookstore"),
        "{err}"
    );
}

#[test]
fn start_pose_inside_a_wall_is_refused() {
    let out = Command::new(env!("CARGO_BIN_EXE_orchestrator"))
        .args([
            "up",
            "--robots",
            "1",
            "--starts",
            "-9.99,-9.99,0",
            "--quiet",
        ])
        .env(
            "SEAL_STATE_DIR",
            std::env::temp_dir().join("seal-cli-test-state"),
        )
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("not free"));
}
