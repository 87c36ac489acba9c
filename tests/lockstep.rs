//! The two-process session in lockstep (`d2m2-driver` + `force-controller`
//! over real iceoryx2 shared memory) reproduces `beatforce simulate`.

use beatforce_integration_tests::{
    TestPrefix, beatforce, bin, largest_axis_difference, stderr, stdout, workspace,
};
use serde_json::Value;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// A session prefix of this test alone, cleaned from /dev/shm when dropped.
fn prefix() -> TestPrefix {
    TestPrefix::new("lk")
}

/// Runs the controller and the driver in lockstep; the `details` of the
/// driver's one-line report (steps, timing, per-axis metrics).
fn lockstep(scenario: &str, duration: &str) -> Value {
    let prefix = prefix();
    let prefix = &prefix.0;
    let mut controller = Command::new(bin("force-controller"))
        .args(["--scenario", scenario, "--duration", duration])
        .args(["--prefix", prefix, "--lockstep"])
        // The two-process loop of `beatforce simulate` (no estimator, no
        // console): the plant's heart truth and the scenario's command.
        .args(["--heart-input", "truth", "--desired-force", "scenario"])
        .current_dir(workspace())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start force-controller");
    let driver = Command::new(bin("d2m2-driver"))
        .args(["--scenario", scenario, "--duration", duration, "--lockstep"])
        .args(["--prefix", prefix])
        .current_dir(workspace())
        .output()
        .expect("run d2m2-driver");
    // The controller ends after its last tick; never leave it behind.
    let end = Instant::now() + Duration::from_secs(30);
    let status = loop {
        if let Some(s) = controller.try_wait().expect("wait force-controller") {
            break s;
        }
        if Instant::now() > end {
            let _ = controller.kill();
            panic!("force-controller did not exit");
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    let out = controller.wait_with_output().expect("controller output");
    assert!(driver.status.success(), "driver: {}", stderr(&driver));
    assert!(status.success(), "controller: {}", stderr(&out));
    let text = stdout(&driver);
    assert_eq!(text.lines().count(), 1, "driver prints one line: {text}");
    let report: Value = serde_json::from_str(&text).expect("driver prints one JSON report");
    assert_eq!(report["process"], "d2m2-driver", "{report}");
    assert_eq!(report["interrupted"], false, "{report}");
    let details = report["details"].clone();
    assert_eq!(details["mode"], "lockstep", "{details}");
    assert_eq!(details["deadline_misses"], 0, "{details}");
    details
}

fn simulate(scenario: &str, duration: &str) -> Value {
    let out = beatforce(&[
        "simulate",
        "--scenario",
        scenario,
        "--duration",
        duration,
        "--json",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    serde_json::from_str(&stdout(&out)).expect("one JSON object")
}

fn compare(duration: &str) {
    let two = lockstep("paper-fig7", duration);
    let one = simulate("paper-fig7", duration);
    assert_eq!(two["steps"], one["steps"], "{two}\n{one}");
    assert_eq!(two["stopped"], Value::Null, "{two}");
    let d = largest_axis_difference(&two["axes"], &one["axes"]);
    eprintln!("paper-fig7 --duration {duration}: largest metric difference {d:e} N");
    assert!(d < 1e-6, "{d}: {two}\n{one}");
}

#[test]
fn lockstep_reproduces_simulate_on_fig7_2s() {
    compare("2");
}

#[test]
fn lockstep_reproduces_simulate_on_fig7_full() {
    compare("15");
}

#[test]
fn both_binaries_answer_help() {
    for name in ["d2m2-driver", "force-controller"] {
        let out = Command::new(bin(name)).arg("--help").output().unwrap();
        assert!(out.status.success(), "{name}");
        assert!(stdout(&out).contains(&format!("Usage: {name}")), "{name}");
        assert!(stdout(&out).contains("--prefix"), "{name}");
    }
}

#[test]
fn a_driver_without_controller_fails_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("d2m2-driver.toml");
    std::fs::write(&cfg, "startup_timeout_s = 0.3\n").unwrap();
    let prefix = prefix();
    let out = Command::new(bin("d2m2-driver"))
        .args([
            "--scenario",
            "paper-fig7",
            "--lockstep",
            "--prefix",
            &prefix.0,
        ])
        .arg("--config")
        .arg(&cfg)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(out.stdout.is_empty());
    assert!(
        stderr(&out).contains("no force controller"),
        "{}",
        stderr(&out)
    );
}
