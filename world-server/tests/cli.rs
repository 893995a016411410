//! The world-server binary refuses bad input with a message naming it.

#![allow(clippy::unwrap_used)] // test and bench code may unwrap

use std::process::Command;

#[test]
fn missing_map_is_named_in_the_error() {
    let out = Command::new(env!("CARGO_BIN_EXE_world-server"))
        .args([
            "--map",
            "/nonexistent/house.yaml",
            "--prefix",
            "seal_cli_t_",
            "--root",
            "/tmp/seal-cli-test/",
        ])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent/house.yaml"));
}

#[test]
fn bad_starts_are_rejected() {
    let out = Command::new(env!("CARGO_BIN_EXE_world-server"))
        .args([
            "--starts",
            "1,2",
            "--prefix",
            "seal_cli_t_",
            "--root",
            "/tmp/seal-cli-test/",
        ])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("1,2"));
}
