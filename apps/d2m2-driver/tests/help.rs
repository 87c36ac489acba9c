//! `d2m2-driver --help` works, an unknown flag or a bad config is refused
//! with status 2, and a driver without a controller gives up cleanly.
//!
//! Besides what it checks, this package-level test makes `cargo test
//! --workspace` build the `d2m2-driver` binary, which `tests/lockstep.rs`
//! runs.

use std::process::Command;

#[test]
fn help_and_unknown_flags() {
    let exe = env!("CARGO_BIN_EXE_d2m2-driver");
    let help = Command::new(exe).arg("--help").output().unwrap();
    assert!(help.status.success());
    assert!(String::from_utf8_lossy(&help.stdout).contains("Usage: d2m2-driver"));
    let bad = Command::new(exe).arg("--no-such-flag").output().unwrap();
    assert_eq!(bad.status.code(), Some(2));
    assert!(bad.stdout.is_empty());
}

#[test]
fn a_bad_config_is_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("d2m2-driver.toml");
    std::fs::write(&cfg, "hold_after_missed = 5000\n").unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_d2m2-driver"))
        .args(["--scenario", "paper-fig6", "--prefix", "cfgbad"])
        .arg("--config")
        .arg(&cfg)
        .current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(out.stdout.is_empty());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("hold_after_missed = 5000 is out of range [0, 1000]"),
        "{err}"
    );
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
}

#[test]
fn real_time_without_a_controller_gives_up_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("d2m2-driver.toml");
    std::fs::write(&cfg, "startup_timeout_s = 0.3\n").unwrap();
    let prefix = format!("drh{}", std::process::id());
    let out = Command::new(env!("CARGO_BIN_EXE_d2m2-driver"))
        .args(["--scenario", "paper-fig6", "--prefix", &prefix])
        .arg("--config")
        .arg(&cfg)
        .current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."))
        .output()
        .unwrap();
    remove_session_files(&prefix);
    assert_eq!(out.status.code(), Some(2));
    assert!(out.stdout.is_empty());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("no force controller"), "{err}");
}

fn remove_session_files(prefix: &str) {
    let start = format!("bf-{prefix}-");
    if let Ok(entries) = std::fs::read_dir("/dev/shm") {
        for e in entries.flatten() {
            if e.file_name().to_string_lossy().starts_with(&start) {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }
}
