//! `beatforce session`: six real OS processes over real iceoryx2 shared
//! memory. Lockstep reproduces `beatforce simulate`; the recording holds
//! every published sample; a replay of it with the same controller is
//! identical; SIGINT stops everything and leaves no iceoryx2 file behind;
//! two sessions with different prefixes run side by side.
//!
//! Nothing here asserts timing (deadline misses, latency): that depends on
//! the machine and belongs to benchmarks and the closing figures.

use beatforce_integration_tests::{
    TestPrefix, beatforce, bin, largest_axis_difference, stderr, stdout, workspace,
};
use serde_json::Value;
use std::collections::BTreeSet;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const RECORDING: &str = "recordings/heart-synthetic-72bpm.mcap";

fn session(prefix: &TestPrefix, out: &Path, extra: &[&str]) -> Value {
    let o = beatforce(
        &[
            &["session", "--json", "--prefix", &prefix.0],
            &["--out", out.to_str().unwrap()][..],
            extra,
        ]
        .concat(),
    );
    assert!(o.status.success(), "session failed: {}", stderr(&o));
    serde_json::from_str(&stdout(&o)).unwrap_or_else(|e| {
        panic!("stdout is not one JSON object ({e}): {}", stdout(&o));
    })
}

/// The checks every finished session must pass.
fn check_complete(s: &Value, prefix: &TestPrefix, out: &Path) {
    let pids: BTreeSet<u64> = s["processes"]
        .as_array()
        .expect("processes")
        .iter()
        .map(|p| p["pid"].as_u64().expect("pid"))
        .collect();
    assert!(pids.len() >= 6, "{pids:?}");
    for p in s["processes"].as_array().unwrap() {
        assert_eq!(p["exit_code"], 0, "{p}");
    }
    let channels = s["recording"]["channels"].as_object().expect("channels");
    assert_eq!(channels.len(), 15, "every channel is listed");
    for (name, c) in channels {
        assert_eq!(c["published"], c["recorded"], "{name}: {c}");
    }
    // The fast channels carried one sample per tick (an interrupted
    // session may have sensed one tick it did not complete).
    let steps = s["control"]["steps"].as_u64().expect("steps");
    let slack = u64::from(s["interrupted"] == true);
    for ch in ["d2m2/measured_js", "d2m2/measured_cf", "heart/measured_cp"] {
        let n = channels[ch]["published"].as_u64().expect("published");
        assert!(
            n >= steps && n <= steps + slack,
            "{ch}: {n} for {steps} steps"
        );
    }
    assert!(
        channels["davinci/measured_cp"]["published"]
            .as_u64()
            .unwrap()
            > 0
    );
    assert_eq!(s["recording"]["complete"], true);
    assert_eq!(s["iceoryx2_leftovers"], 0);
    assert!(beatforce_files(&prefix.0).is_empty());
    assert!(out.is_file(), "{}", out.display());
}

/// Files of a prefix in /dev/shm and /tmp/iceoryx2 (what iceoryx2 creates).
fn beatforce_files(prefix: &str) -> Vec<String> {
    let start = format!("bf-{prefix}-");
    let mut found = Vec::new();
    for dir in [
        "/dev/shm",
        "/tmp/iceoryx2",
        "/tmp/iceoryx2/nodes",
        "/tmp/iceoryx2/services",
    ] {
        if let Ok(entries) = std::fs::read_dir(dir) {
            for e in entries.flatten() {
                let n = e.file_name().to_string_lossy().into_owned();
                if n.starts_with(&start) {
                    found.push(format!("{dir}/{n}"));
                }
            }
        }
    }
    found
}

#[test]
fn a_lockstep_session_reproduces_simulate_and_replays_identically() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("lockstep.mcap");
    let prefix = TestPrefix::new("sl");
    let s = session(&prefix, &out, &["--lockstep", "--duration", "8"]);
    check_complete(&s, &prefix, &out);
    assert_eq!(s["mode"], "lockstep");
    assert_eq!(s["control"]["deadline_misses"], 0);

    let sim = beatforce(&[
        "simulate",
        "--scenario",
        "paper-fig7",
        "--heart",
        RECORDING,
        "--heart-estimated",
        "--duration",
        "8",
        "--json",
    ]);
    assert!(sim.status.success(), "{}", stderr(&sim));
    let sim: Value = serde_json::from_str(&stdout(&sim)).unwrap();
    assert_eq!(s["control"]["steps"], sim["steps"]);
    let d = largest_axis_difference(&s["force"]["axes"], &sim["axes"]);
    eprintln!("lockstep session vs simulate: largest metric difference {d:e} N");
    assert!(d < 1e-6, "{d}\n{s}\n{sim}");

    // The same controller on the recorded inputs: identical commands.
    let r = beatforce(&["replay", out.to_str().unwrap(), "--json"]);
    assert!(r.status.success(), "{}", stderr(&r));
    let r: Value = serde_json::from_str(&stdout(&r)).unwrap();
    assert!(r["replayed"].as_u64().unwrap() > 10_000, "{r}");
    assert_eq!(r["replayed"], r["identical"], "{r}");
    // The file holds every channel, as many messages as were published.
    for (name, c) in s["recording"]["channels"].as_object().unwrap() {
        assert_eq!(r["channels"][name], c["published"], "{name}");
    }
    // Another controller differs, and the replay says so.
    let r = beatforce(&[
        "replay",
        out.to_str().unwrap(),
        "--controller",
        "pi",
        "--json",
    ]);
    assert!(r.status.success(), "{}", stderr(&r));
    let r: Value = serde_json::from_str(&stdout(&r)).unwrap();
    assert!(
        r["identical"].as_u64().unwrap() < r["replayed"].as_u64().unwrap(),
        "{r}"
    );
}

#[test]
fn two_real_time_sessions_run_side_by_side() {
    let dir = tempfile::tempdir().unwrap();
    let (pa, pb) = (TestPrefix::new("sa"), TestPrefix::new("sb"));
    let (oa, ob) = (dir.path().join("a.mcap"), dir.path().join("b.mcap"));
    let run = |p: &TestPrefix, o: &Path| {
        Command::new(bin("beatforce"))
            .args(["session", "--json", "--duration", "3", "--prefix", &p.0])
            .arg("--out")
            .arg(o)
            .current_dir(workspace())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start a session")
    };
    let (a, b) = (run(&pa, &oa), run(&pb, &ob));
    let (a, b) = (a.wait_with_output().unwrap(), b.wait_with_output().unwrap());
    for (o, p, out) in [(&a, &pa, &oa), (&b, &pb, &ob)] {
        assert!(o.status.success(), "{}", stderr(o));
        let s: Value = serde_json::from_str(&stdout(o)).unwrap();
        assert_eq!(s["mode"], "real-time");
        // 3 s at 0.7 ms: each session ran its own ticks, none of the other's.
        assert_eq!(s["control"]["steps"], 4286, "{s}");
        check_complete(&s, p, out);
    }
    let pids = |o: &std::process::Output| -> BTreeSet<u64> {
        let s: Value = serde_json::from_str(&stdout(o)).unwrap();
        s["processes"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| p["pid"].as_u64().unwrap())
            .collect()
    };
    assert!(pids(&a).is_disjoint(&pids(&b)));
}

#[test]
fn sigint_stops_every_process_and_leaves_nothing_behind() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("int.mcap");
    let prefix = TestPrefix::new("si");
    let child = Command::new(bin("beatforce"))
        .args([
            "session",
            "--json",
            "--duration",
            "600",
            "--prefix",
            &prefix.0,
        ])
        .arg("--out")
        .arg(&out)
        .current_dir(workspace())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Wait until the driver runs (the recorder has then been writing).
    let end = Instant::now() + Duration::from_secs(60);
    while !driver_running(&prefix.0) {
        assert!(Instant::now() < end, "the session never started");
        std::thread::sleep(Duration::from_millis(100));
    }
    std::thread::sleep(Duration::from_secs(1));
    let kill = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let o = child.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let s: Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!(s["interrupted"], true);
    for p in s["processes"].as_array().unwrap() {
        let pid = p["pid"].as_u64().unwrap();
        assert!(
            !Path::new(&format!("/proc/{pid}")).exists(),
            "{p} is still running"
        );
    }
    assert!(s["control"]["steps"].as_u64().unwrap() > 100, "{s}");
    check_complete(&s, &prefix, &out);
}

/// Whether the d2m2-driver of `prefix` has started (its process exists).
fn driver_running(prefix: &str) -> bool {
    let Ok(procs) = std::fs::read_dir("/proc") else {
        return false;
    };
    procs.flatten().any(|p| {
        std::fs::read(p.path().join("cmdline")).is_ok_and(|c| {
            let c = String::from_utf8_lossy(&c);
            c.contains("d2m2-driver") && c.contains(prefix)
        })
    })
}
