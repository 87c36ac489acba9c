//! The recorder records what a session publishes, exactly: start it on a
//! private prefix, wait for its Running heartbeat, publish known samples on
//! three channels, SIGINT it, and read the file back.

use beatforce_ipc::{
    Channel, Delivery, HeartEstimate, Heartbeat, JointState, Message, ProcessKind, ProcessState,
    Session, SessionConfig, SubscriberOptions, TipWrench, monotonic_now_ns, remove_session_files,
};
use beatforce_recording::Recording;
use std::io::Read;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const N: usize = 200;

/// Kills the recorder (if still running) and removes the session's files.
struct Cleanup {
    child: Option<Child>,
    prefix: String,
}

impl Drop for Cleanup {
    fn drop(&mut self) {
        if let Some(c) = self.child.as_mut() {
            let _ = c.kill();
            let _ = c.wait();
        }
        remove_session_files(&self.prefix, None);
        if let Ok(entries) = std::fs::read_dir("/dev/shm") {
            let start = format!("bf-{}-", self.prefix);
            for e in entries.flatten() {
                if e.file_name().to_string_lossy().starts_with(&start) {
                    let _ = std::fs::remove_file(e.path());
                }
            }
        }
    }
}

fn bit_eq<T: std::fmt::Debug>(a: &[T], b: &[T]) -> bool {
    format!("{a:?}") == format!("{b:?}")
}

#[test]
fn records_exactly_what_was_published() {
    let prefix = format!("rec{}", std::process::id());
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("session.mcap");
    let mut guard = Cleanup {
        child: None,
        prefix: prefix.clone(),
    };
    let child = Command::new(env!("CARGO_BIN_EXE_recorder"))
        .args([
            "--scenario",
            "paper-fig6",
            "--prefix",
            &prefix,
            "--lockstep",
            "--duration",
            "1.5",
            "--controller",
            "paper",
            "--heart-input",
            "truth",
            "--noise-mm",
            "0.1",
            "--out",
        ])
        .arg(&out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let pid = child.id();
    guard.child = Some(child);

    let session = Session::open(
        &SessionConfig::new(prefix.as_str())
            .node_name("test")
            .delivery(Delivery::Lossless), // the recorder runs with --lockstep
    )
    .unwrap();
    let mut hb = session
        .subscriber::<Heartbeat>(
            Channel::Heartbeat(ProcessKind::Recorder),
            SubscriberOptions::new(),
        )
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(30);
    let mut running = false;
    while !running && Instant::now() < deadline {
        let _ = hb.wait_until(Instant::now() + Duration::from_millis(50));
        while let Some(b) = hb.try_receive(monotonic_now_ns()).unwrap() {
            running |= b.state() == Some(ProcessState::Running) && b.pid == pid;
        }
    }
    assert!(running, "no Running heartbeat from the recorder");

    let mut js_pub = session
        .publisher::<JointState>(Channel::D2m2MeasuredJs)
        .unwrap();
    let mut cf_pub = session
        .publisher::<TipWrench>(Channel::D2m2MeasuredCf)
        .unwrap();
    let mut est_pub = session
        .publisher::<HeartEstimate>(Channel::HeartEstimate)
        .unwrap();
    let (mut js, mut cf, mut est) = (Vec::new(), Vec::new(), Vec::new());
    for i in 0..N {
        let ns = monotonic_now_ns();
        let x = i as f64 * 1e-3 + 1.0 / 3.0 * 1e-9;
        let mut m = JointState::new(ns, i as u64, [x, -x, 0.1, -0.0, 5e-324], [x * 7.0; 5]);
        m.set_seq(js_pub.send(&m).unwrap().seq);
        js.push(m);
        let mut m = TipWrench::new(ns, i as u64, [0.1 * x, 0.2, -1.0 / 7.0]);
        m.set_seq(cf_pub.send(&m).unwrap().seq);
        cf.push(m);
        let mut m = HeartEstimate::new(
            ns,
            [x * 0.01; 3],
            [0.001; 3],
            [0.1; 3],
            0.0005,
            i as u64 * 1000,
            i > 10,
            false,
        );
        m.set_seq(est_pub.send(&m).unwrap().seq);
        est.push(m);
        if i % 50 == 49 {
            // Let a drain or two happen in between.
            std::thread::sleep(Duration::from_millis(30));
        }
    }

    // The publishers leave before the recorder stops (as in a session): what
    // they sent since the last drain is still recorded.
    drop((js_pub, cf_pub, est_pub));
    let status = Command::new("kill")
        .args(["-INT", &pid.to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    let mut child = guard.child.take().unwrap();
    let deadline = Instant::now() + Duration::from_secs(20);
    let code = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        assert!(Instant::now() < deadline, "the recorder did not exit");
        std::thread::sleep(Duration::from_millis(20));
    };
    let mut stdout = String::new();
    let mut stderr = String::new();
    child
        .stdout
        .take()
        .unwrap()
        .read_to_string(&mut stdout)
        .unwrap();
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut stderr)
        .unwrap();
    assert_eq!(code.code(), Some(0), "{stderr}");
    assert_eq!(stdout.lines().count(), 1, "{stdout}");
    let report: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
    assert_eq!(report["process"], "recorder");
    assert_eq!(report["interrupted"], true);
    for ch in [
        Channel::D2m2MeasuredJs,
        Channel::D2m2MeasuredCf,
        Channel::HeartEstimate,
    ] {
        assert_eq!(report["details"]["recorded"][ch.name()], N, "{ch}");
        assert_eq!(report["received"][ch.name()]["accepted"], N, "{ch}");
        assert_eq!(report["received"][ch.name()]["lost"], 0, "{ch}");
        assert_eq!(report["received"][ch.name()]["rejected"], 0, "{ch}");
    }
    assert_eq!(report["details"]["recorded"]["d2m2/servo_jf"], 0);
    // Its own heartbeat: every beat recorded, the goodbye included.
    let beats = report["published"]["recorder/heartbeat"].as_u64().unwrap();
    assert!(beats >= 3, "{report}");
    assert_eq!(report["details"]["recorded"]["recorder/heartbeat"], beats);
    assert_eq!(
        report["details"]["path"],
        out.display().to_string().as_str()
    );
    assert_eq!(
        report["details"]["bytes"].as_u64().unwrap(),
        std::fs::metadata(&out).unwrap().len()
    );
    assert!(!dir.path().join("session.mcap.partial").exists());
    assert!(
        report["details"]["chunks"].as_u64().unwrap() >= 1,
        "{report}"
    );
    assert_eq!(report["details"]["moved_aside"], serde_json::Value::Null);
    for ch in [Channel::D2m2MeasuredJs, Channel::HeartEstimate] {
        let c = &report["details"]["channels"][ch.name()];
        assert_eq!(c["publishers"], 1, "{ch}: {c}");
        assert_eq!(c["publishers_left"], 1, "{ch}: {c}");
        assert_eq!(c["missed_at_join"], 0, "{ch}: {c}");
        assert_eq!(c["refused"], 0, "{ch}: {c}");
    }
    let procs = report["details"]["processes"].as_array().unwrap();
    assert!(
        procs
            .iter()
            .any(|p| p["pid"] == pid && p["kind"] == "recorder" && p["end"] == "stopped"),
        "{report}"
    );

    let rec = Recording::read(&out).unwrap();
    assert!(bit_eq(&rec.joint_states, &js));
    assert!(bit_eq(&rec.tip_wrenches, &cf));
    assert!(bit_eq(&rec.heart_estimates, &est));
    assert!(rec.torque_commands.is_empty() && rec.console_commands.is_empty());
    assert_eq!(rec.meta.scenario, "paper-fig6");
    assert_eq!(rec.meta.controller, "paper");
    assert_eq!(rec.meta.duration_s, Some(1.5));
    assert_eq!(rec.meta.noise_mm, Some(0.1));
    assert!(rec.meta.lockstep);
    assert_eq!(rec.meta.prefix, prefix);
    assert_eq!(rec.meta.heart_input.name(), "truth");
    // Its own heartbeat: Starting, Running, …
    let own = rec.heartbeats_of(ProcessKind::Recorder);
    assert!(own.iter().all(|h| h.pid == pid));
    assert_eq!(own.first().unwrap().state(), Some(ProcessState::Starting));
    assert_eq!(own.last().unwrap().state(), Some(ProcessState::Stopping));

    drop((hb, session));
    drop(guard);
    let start = format!("bf-{prefix}-");
    let left: Vec<_> = std::fs::read_dir("/dev/shm")
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().starts_with(&start))
        .collect();
    assert!(left.is_empty(), "{left:?}");
}
