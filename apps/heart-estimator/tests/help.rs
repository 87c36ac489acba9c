//! `heart-estimator --help` works and an unknown flag is refused with status 2.
//!
//! Besides what it checks, this package-level test makes `cargo test
//! --workspace` build the `heart-estimator` binary.

use std::process::Command;

#[test]
fn help_and_unknown_flags() {
    let exe = env!("CARGO_BIN_EXE_heart-estimator");
    let help = Command::new(exe).arg("--help").output().unwrap();
    assert!(help.status.success());
    let text = String::from_utf8_lossy(&help.stdout);
    assert!(text.contains("Usage: heart-estimator"), "{text}");
    assert!(text.contains("--prefix"), "{text}");
    let bad = Command::new(exe).arg("--no-such-flag").output().unwrap();
    assert_eq!(bad.status.code(), Some(2));
    assert!(bad.stdout.is_empty());
}

#[test]
fn an_unknown_estimator_is_refused_in_one_line() {
    let exe = env!("CARGO_BIN_EXE_heart-estimator");
    let out = Command::new(exe)
        .args([
            "--scenario",
            "paper-fig7",
            "--estimator",
            "kalman",
            "--prefix",
            "hestbad",
        ])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(out.stdout.is_empty());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--estimator kalman"), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
}
