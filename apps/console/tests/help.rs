//! `console --help` works and bad input is refused with status 2.
//!
//! Besides what it checks, this package-level test makes `cargo test
//! --workspace` build the `console` binary, which the session tests run.

use std::process::Command;

#[test]
fn help_and_unknown_flags() {
    let exe = env!("CARGO_BIN_EXE_console");
    let help = Command::new(exe).arg("--help").output().unwrap();
    assert!(help.status.success());
    let text = String::from_utf8_lossy(&help.stdout);
    assert!(text.contains("Usage: console"), "{text}");
    assert!(text.contains("--script"), "{text}");
    assert!(text.contains("--lockstep"), "{text}");
    let bad = Command::new(exe).arg("--no-such-flag").output().unwrap();
    assert_eq!(bad.status.code(), Some(2));
    assert!(bad.stdout.is_empty());
}

#[test]
fn a_bad_script_is_one_line_and_status_2() {
    let dir = std::env::temp_dir().join(format!("bf-console-help-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let script = dir.join("bad.toml");
    std::fs::write(
        &script,
        "[[event]]\nt_s = 0.0\ndesired_force_n = [11.0, 0.0, 0.0]\nmode = \"force\"\ndeadman = true\nclutch = false\n",
    )
    .unwrap();
    let exe = env!("CARGO_BIN_EXE_console");
    let out = Command::new(exe)
        .args(["--scenario", "paper-fig7", "--script"])
        .arg(&script)
        .output()
        .unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    assert_eq!(out.status.code(), Some(2));
    assert!(out.stdout.is_empty());
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("event 0: desired_force_n"), "{err}");
}
