//! The tracker → estimator chain over real iceoryx2 shared memory equals the
//! in-process simulation's estimator (`Simulation::run_with`): this test is
//! the driver. It starts `heart-estimator` and `davinci-tracker` in lockstep
//! on a prefix of its own, publishes the joint-state tick `n` (stamped
//! `tick_ns(n)`), waits for the estimate stamped `tick_ns(n)`, and compares
//! it with the same tracking emulation and estimator stepped in this test
//! exactly as `run_with` steps them.
//!
//! Run from the workspace root (the processes resolve the recording path
//! from there). `davinci-tracker` is another package's binary: `cargo test
//! --workspace` builds it next to `heart-estimator`.

use beatforce_app::{SessionArgs, TrackingArgs};
use beatforce_estimate::HeartEstimator;
use beatforce_heart::HeartSource;
use beatforce_ipc::{
    Channel, HeartEstimate, JointState, SubscriberOptions, WaitOutcome, remove_session_files,
};
use beatforce_sim::{tick_ns, tick_time_s, tracking_emulation};
use serde_json::Value;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const SCENARIO: &str = "paper-fig7";
const HEART: &str = "recordings/heart-synthetic-72bpm.mcap";
const DURATION_S: f64 = 8.0;

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn tracker_exe() -> PathBuf {
    let path = Path::new(env!("CARGO_BIN_EXE_heart-estimator"))
        .with_file_name(format!("davinci-tracker{}", std::env::consts::EXE_SUFFIX));
    assert!(
        path.exists(),
        "{} not built: build both processes (`cargo test --workspace`, or `cargo build -p \
         beatforce-davinci-tracker` into the same target directory) before this test",
        path.display()
    );
    path
}

/// The children and the session's files, cleaned up however the test ends.
struct Cleanup {
    prefix: String,
    children: Vec<(&'static str, Child)>,
}

impl Drop for Cleanup {
    fn drop(&mut self) {
        for (_, c) in &mut self.children {
            let _ = c.kill();
            let _ = c.wait();
        }
        remove_session_files(&self.prefix, None);
    }
}

fn spawn(exe: &Path, prefix: &str) -> Child {
    Command::new(exe)
        .args(["--scenario", SCENARIO, "--heart", HEART, "--lockstep"])
        .args(["--duration", &DURATION_S.to_string(), "--prefix", prefix])
        .current_dir(workspace())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("start {}: {e}", exe.display()))
}

/// Waits (≤ 30 s) for a child to exit; its status, stdout and stderr.
fn finish(name: &str, child: &mut Child) -> (std::process::ExitStatus, String, String) {
    let end = Instant::now() + Duration::from_secs(30);
    let status = loop {
        if let Some(s) = child.try_wait().expect("try_wait") {
            break s;
        }
        assert!(Instant::now() < end, "{name} did not exit");
        std::thread::sleep(Duration::from_millis(10));
    };
    let mut out = String::new();
    let mut err = String::new();
    child
        .stdout
        .take()
        .unwrap()
        .read_to_string(&mut out)
        .unwrap();
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut err)
        .unwrap();
    (status, out, err)
}

#[test]
fn the_chain_reproduces_the_in_process_estimator() {
    let prefix = format!("hest{}", std::process::id());
    let tracker_exe = tracker_exe();
    // The processes' flags; the recording by its absolute path here, since
    // this test does not run from the workspace root.
    let session_args = SessionArgs {
        scenario: SCENARIO.into(),
        prefix: prefix.clone(),
        duration: Some(DURATION_S),
        heart: Some(workspace().join(HEART).display().to_string()),
        lockstep: true,
    };
    let tracking = TrackingArgs {
        estimator: "fourier-ekf".into(),
        rate_hz: 25.0,
        latency_ms: 50.0,
        noise_mm: None,
        dropout: 0.0,
        blend_s: 0.25,
    };
    // The reference, built as `beatforce simulate --heart-estimated` builds it.
    let scenario = session_args.scenario().expect("scenario");
    let source = HeartSource::load(&scenario.heart.source, scenario.seed).expect("heart");
    let mut tracker = tracking_emulation(
        &scenario,
        source.truth(),
        source.tracked().expect("a moving heart"),
        tracking.tracker(&source, scenario.seed),
    )
    .expect("tracker");
    let estimator = tracking.estimator().expect("estimator");
    let mut state = estimator.initial_state();
    let steps = (DURATION_S / scenario.control_period_s).round() as usize;

    let mut guard = Cleanup {
        prefix: prefix.clone(),
        children: Vec::new(),
    };
    let session = beatforce_app::open_session(&prefix, "chain_test_driver", true).expect("session");
    let mut est_sub = session
        .subscriber::<HeartEstimate>(
            Channel::HeartEstimate,
            SubscriberOptions::new().buffer_size(64),
        )
        .expect("estimate subscriber");
    let mut js_pub = session
        .publisher::<JointState>(Channel::D2m2MeasuredJs)
        .expect("joint-state publisher");
    let estimator_exe = Path::new(env!("CARGO_BIN_EXE_heart-estimator"));
    guard
        .children
        .push(("heart-estimator", spawn(estimator_exe, &prefix)));
    guard
        .children
        .push(("davinci-tracker", spawn(&tracker_exe, &prefix)));

    // Both processes are up once the tracker follows the tick and the
    // estimator publishes (each created its subscribers before that).
    let up = Instant::now() + Duration::from_secs(20);
    while js_pub.subscriber_count() == 0 || est_sub.publisher_count() == 0 {
        for (name, c) in &mut guard.children {
            if let Some(s) = c.try_wait().unwrap() {
                let mut err = String::new();
                c.stderr.take().unwrap().read_to_string(&mut err).unwrap();
                panic!("{name} exited at start-up ({s}): {err}");
            }
        }
        assert!(Instant::now() < up, "the processes did not come up");
        std::thread::sleep(Duration::from_millis(5));
    }

    let started = Instant::now();
    let mut max_dx = 0.0f64;
    let mut max_dxd = 0.0f64;
    let mut flag_mismatches = 0usize;
    let mut converged_at_s = None;
    let mut reference_usable_at_s = None;
    for n in 0..steps {
        let ns = tick_ns(&scenario, n);
        let t = tick_time_s(&scenario, n);
        js_pub
            .send(&JointState::new(ns, n as u64, [0.0; 5], [0.0; 5]))
            .expect("send tick");
        while let Some(sample) = tracker.poll(t) {
            estimator.update(&mut state, &sample);
        }
        let reference = estimator.estimate(&state, t);
        let deadline = Instant::now() + Duration::from_secs(10);
        let got = loop {
            if let Some(e) = est_sub.try_receive(ns).expect("receive") {
                assert_eq!(e.stamp.capture_ns, ns, "tick {n}: estimate of another tick");
                break e;
            }
            assert!(Instant::now() < deadline, "no estimate for tick {n}");
            match est_sub
                .wait_until(deadline.min(Instant::now() + Duration::from_millis(50)))
                .expect("wait")
            {
                WaitOutcome::PublisherLeft => panic!("the estimator left at tick {n}"),
                _ => continue,
            }
        };
        for i in 0..3 {
            max_dx = max_dx.max((got.x_m[i] - reference.motion.position_m[i]).abs());
            max_dxd = max_dxd.max((got.xd_m_s[i] - reference.motion.velocity_m_s[i]).abs());
        }
        let converged = got.converged() == Some(true);
        let stale = got.tracking_stale() == Some(true);
        if (converged, stale) != (reference.converged, reference.tracking_stale) {
            flag_mismatches += 1;
        }
        if converged && !stale && converged_at_s.is_none() {
            converged_at_s = Some(t);
        }
        if reference.converged && !reference.tracking_stale && reference_usable_at_s.is_none() {
            reference_usable_at_s = Some(t);
        }
    }
    let wall_s = started.elapsed().as_secs_f64();
    // The driver leaves: the tracker ends, then the estimator.
    drop(js_pub);
    drop(est_sub);
    drop(session);
    let mut reports = Vec::new();
    for (name, child) in &mut guard.children {
        let (status, out, err) = finish(name, child);
        assert!(status.success(), "{name}: {status}: {err}");
        assert_eq!(out.lines().count(), 1, "{name}: one report line: {out}");
        let report: Value = serde_json::from_str(&out).expect("report JSON");
        reports.push(report);
    }
    guard.children.clear();
    drop(guard);
    let leftovers = beatforce_ipc::session_files(&prefix, None);

    let estimator_report = &reports[0];
    let tracker_report = &reports[1];
    eprintln!(
        "chain: {steps} ticks in {wall_s:.2} s ({:.1} µs/tick); max |Δx| = {max_dx:.3e} m, \
         max |Δẋ| = {max_dxd:.3e} m/s, flag mismatches {flag_mismatches}; usable at \
         {converged_at_s:?} s (reference {reference_usable_at_s:?} s)\n  tracker: {}\n  \
         estimator: {}",
        wall_s * 1e6 / steps as f64,
        tracker_report["details"],
        estimator_report["details"],
    );
    assert!(max_dx < 1e-9, "max |Δx| = {max_dx:e} m");
    assert!(converged_at_s.is_some(), "the estimate never converged");
    assert_eq!(flag_mismatches, 0);
    let steps = steps as u64;
    assert_eq!(tracker_report["details"]["ticks"], steps);
    assert_eq!(estimator_report["details"]["ticks"], steps);
    assert_eq!(
        estimator_report["details"]["updates"],
        tracker_report["details"]["samples"]
    );
    assert_eq!(
        estimator_report["details"]["converged_at_s"].as_f64(),
        converged_at_s
    );
    assert_eq!(estimator_report["published"]["heart/estimate"], steps);
    assert_eq!(
        tracker_report["published"]["davinci/operating_state"],
        steps
    );
    assert_eq!(
        tracker_report["received"]["d2m2/measured_js"]["accepted"],
        steps
    );
    assert_eq!(estimator_report["interrupted"], false);
    assert!(leftovers.is_empty(), "left behind: {leftovers:?}");
}
