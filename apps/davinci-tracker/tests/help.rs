//! `davinci-tracker --help` works and an unknown flag is refused with status 2.
//!
//! Besides what it checks, this package-level test makes `cargo test
//! --workspace` build the `davinci-tracker` binary, which the chain test of
//! `apps/heart-estimator/tests/` runs.

use std::process::Command;

#[test]
fn help_and_unknown_flags() {
    let exe = env!("CARGO_BIN_EXE_davinci-tracker");
    let help = Command::new(exe).arg("--help").output().unwrap();
    assert!(help.status.success());
    let text = String::from_utf8_lossy(&help.stdout);
    assert!(text.contains("Usage: davinci-tracker"), "{text}");
    assert!(text.contains("--prefix"), "{text}");
    let bad = Command::new(exe).arg("--no-such-flag").output().unwrap();
    assert_eq!(bad.status.code(), Some(2));
    assert!(bad.stdout.is_empty());
}

#[test]
fn a_still_heart_is_refused_in_one_line() {
    let exe = env!("CARGO_BIN_EXE_davinci-tracker");
    let out = Command::new(exe)
        .args([
            "--scenario",
            "paper-fig7",
            "--heart",
            "none",
            "--prefix",
            "dvtnone",
        ])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(out.stdout.is_empty());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("nothing to track"), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
}
