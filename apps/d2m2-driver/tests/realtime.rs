//! The driver in real time, for 1 s of `paper-fig6` (1429 ticks), against a
//! controller: a minimal one inside this test (gravity compensation plus
//! damping: it always exists), and the workspace's `force-controller`
//! binary when it was built next to this one.
//!
//! No timing thresholds are asserted (machines vary; timing belongs in
//! benchmarks): only that the run completes, counts its ticks, measures a
//! latency and prints its one-line report.

use beatforce_ipc::{
    Channel, HeartTruth, JointState, JointTorqueCommand, SubscriberOptions, TipWrench, WaitOutcome,
    monotonic_now_ns,
};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

const STEPS: u64 = 1429; // round(1.0 / 0.0007)

/// A session prefix of one test; its files go when dropped
/// (`beatforce_ipc::remove_session_files`).
struct Prefix(String);

impl Prefix {
    fn new(tag: &str) -> Self {
        Self(format!("drt{}{tag}", std::process::id()))
    }
}

impl Drop for Prefix {
    fn drop(&mut self) {
        beatforce_ipc::remove_session_files(&self.0, None);
    }
}

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn driver(prefix: &str) -> Output {
    Command::new(env!("CARGO_BIN_EXE_d2m2-driver"))
        .args([
            "--scenario",
            "paper-fig6",
            "--duration",
            "1",
            "--prefix",
            prefix,
        ])
        .current_dir(workspace())
        .output()
        .expect("run d2m2-driver")
}

/// The report line, checked for what every real-time run must show;
/// `complete`: the run also went through all its ticks.
fn check_report(out: &Output, complete: bool) -> Value {
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{stderr}");
    assert_eq!(stdout.lines().count(), 1, "{stdout}");
    let r: Value = serde_json::from_str(&stdout).expect("one JSON report");
    assert_eq!(r["process"], "d2m2-driver");
    assert_eq!(r["interrupted"], false);
    let d = &r["details"];
    assert_eq!(d["mode"], "real-time");
    assert_eq!(d["scenario"], "paper-fig6");
    let steps = d["steps"].as_u64().expect("steps");
    if complete {
        assert_eq!(steps, STEPS, "{d}");
        assert_eq!(d["stopped"], Value::Null, "{d}");
    }
    assert!(steps > 0 && steps <= STEPS, "{d}");
    for ch in ["heart/measured_cp", "d2m2/measured_cf", "d2m2/measured_js"] {
        // A run stopped while sensing has sent that tick's first channels.
        let sent = r["published"][ch].as_u64().expect("published");
        assert!(
            sent == steps || (!complete && sent == steps + 1),
            "{ch}: {r}"
        );
    }
    assert!(
        r["published"]["d2m2_driver/heartbeat"].as_u64().unwrap() >= 2,
        "{r}"
    );
    for key in ["period_us_p50", "period_us_p99", "period_us_max"] {
        assert!(d[key].as_f64().unwrap() > 0.0, "{key}: {d}");
    }
    for key in ["deadline_misses", "late_commands", "held_steps"] {
        assert!(d[key].as_u64().is_some(), "{key}: {d}");
    }
    for axis in ["x", "y", "z"] {
        assert!(d["axes"][axis]["peak_force_n"].as_f64().is_some(), "{d}");
    }
    eprintln!("{r}");
    r
}

/// A minimal real-time controller on this test's thread: for every joint
/// state, gravity compensation plus joint damping, stamped as the tick.
fn minimal_controller(prefix: String, stop: Arc<AtomicBool>) -> std::thread::JoinHandle<u64> {
    std::thread::spawn(move || {
        let robot = beatforce_d2m2::D2m2::default_model().unwrap();
        let session = beatforce_app::open_session(&prefix, "test_controller", false).unwrap();
        let opts = SubscriberOptions::new();
        let mut js = session
            .subscriber::<JointState>(Channel::D2m2MeasuredJs, opts)
            .unwrap();
        let _cf = session
            .subscriber::<TipWrench>(Channel::D2m2MeasuredCf, opts)
            .unwrap();
        let _heart = session
            .subscriber::<HeartTruth>(Channel::HeartMeasuredCp, opts)
            .unwrap();
        let mut jf = session
            .publisher::<JointTorqueCommand>(Channel::D2m2ServoJf)
            .unwrap();
        let mut sent = 0;
        let mut seen = false;
        let end = Instant::now() + Duration::from_secs(30);
        while !stop.load(Ordering::SeqCst) && Instant::now() < end {
            match js
                .wait_until(Instant::now() + Duration::from_millis(50))
                .unwrap()
            {
                WaitOutcome::PublisherLeft if seen => break,
                _ => {}
            }
            if let Some(s) = js.receive_latest(monotonic_now_ns()).unwrap() {
                seen = true;
                let q = beatforce_d2m2::Vector5::from(s.q_rad);
                let qd = beatforce_d2m2::Vector5::from(s.qd_rad_s);
                let tau = robot.clamp_torque(&(robot.gravity_torque(&q) - qd * 0.5));
                jf.send(&JointTorqueCommand::new(
                    s.stamp.capture_ns,
                    s.step,
                    tau.into(),
                ))
                .unwrap();
                sent += 1;
            }
        }
        sent
    })
}

#[test]
fn real_time_with_a_minimal_controller() {
    let prefix = Prefix::new("m");
    let stop = Arc::new(AtomicBool::new(false));
    let controller = minimal_controller(prefix.0.clone(), Arc::clone(&stop));
    let out = driver(&prefix.0);
    stop.store(true, Ordering::SeqCst);
    let sent = controller.join().expect("controller thread");
    let r = check_report(&out, true);
    let d = &r["details"];
    assert!(sent > 0);
    assert!(d["latency_us"]["p50"].as_f64().unwrap() > 0.0, "{d}");
    assert!(
        r["received"]["d2m2/servo_jf"]["accepted"].as_u64().unwrap() > 0,
        "{r}"
    );
}

/// Ends `child` (started by this test) if it is still running.
fn reap(mut child: Child) -> Output {
    let end = Instant::now() + Duration::from_secs(10);
    while child.try_wait().ok().flatten().is_none() && Instant::now() < end {
        std::thread::sleep(Duration::from_millis(20));
    }
    if child.try_wait().ok().flatten().is_none() {
        let _ = child.kill();
    }
    child.wait_with_output().expect("controller output")
}

#[test]
fn real_time_with_the_force_controller() {
    let exe = Path::new(env!("CARGO_BIN_EXE_d2m2-driver"))
        .with_file_name(format!("force-controller{}", std::env::consts::EXE_SUFFIX));
    assert!(
        exe.exists(),
        "{} is not built (cargo test --workspace builds it)",
        exe.display()
    );
    let prefix = Prefix::new("f");
    // The two-process loop: the plant's heart truth, the scenario's command.
    let controller = Command::new(&exe)
        .args(["--scenario", "paper-fig6", "--duration", "1"])
        .args(["--prefix", &prefix.0])
        .args(["--heart-input", "truth", "--desired-force", "scenario"])
        .current_dir(workspace())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start force-controller");
    let out = driver(&prefix.0);
    let ctl = reap(controller);
    assert!(
        ctl.status.success(),
        "{}",
        String::from_utf8_lossy(&ctl.stderr)
    );
    let r = check_report(&out, true);
    assert!(
        r["received"]["d2m2/servo_jf"]["accepted"].as_u64().unwrap() > 0,
        "{r}"
    );
    assert!(
        r["details"]["latency_us"]["p50"].as_f64().unwrap() > 0.0,
        "{r}"
    );
}
