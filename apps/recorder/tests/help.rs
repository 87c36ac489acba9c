//! `recorder --help` works and bad flags are refused with status 2.
//!
//! Besides what it checks, this package-level test makes `cargo test
//! --workspace` build the `recorder` binary.

use std::process::Command;

#[test]
fn help_and_unknown_flags() {
    let exe = env!("CARGO_BIN_EXE_recorder");
    let help = Command::new(exe).arg("--help").output().unwrap();
    assert!(help.status.success());
    let text = String::from_utf8_lossy(&help.stdout);
    assert!(text.contains("Usage: recorder"), "{text}");
    for flag in [
        "--scenario",
        "--prefix",
        "--controller",
        "--heart-input",
        "--desired-force",
        "--rate-hz",
        "--out",
        "--config",
    ] {
        assert!(text.contains(flag), "{flag}");
    }
    let bad = Command::new(exe).arg("--no-such-flag").output().unwrap();
    assert_eq!(bad.status.code(), Some(2));
    assert!(bad.stdout.is_empty());
}

#[test]
fn bad_values_are_one_line_errors_before_anything_is_created() {
    let exe = env!("CARGO_BIN_EXE_recorder");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("x.mcap");
    for (extra, needle) in [
        (vec!["--controller", "magic"], "--controller magic: unknown"),
        (vec!["--heart-input", "both"], "--heart-input both: unknown"),
        (vec!["--desired-force", "x"], "--desired-force x: unknown"),
        (vec!["--estimator", "oracle"], "--estimator oracle: unknown"),
    ] {
        let o = Command::new(exe)
            .args(["--scenario", "paper-fig6", "--prefix", "rechelp", "--out"])
            .arg(&out)
            .args(&extra)
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(2), "{extra:?}");
        assert!(o.stdout.is_empty());
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(needle), "{err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    }
    assert!(std::fs::read_dir(dir.path()).unwrap().next().is_none());
}
