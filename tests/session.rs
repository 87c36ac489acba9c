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
use std::process::{Child, Command, Stdio};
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
    let child = spawn_long_session(&prefix, &out);
    // Wait until the driver runs (the recorder has then been writing).
    wait_for_driver(&prefix.0);
    std::thread::sleep(Duration::from_secs(1));
    // SAF-NET-1: no process of the session (the supervisor included) holds
    // a TCP, UDP or raw socket; iceoryx2 talks over shared memory and Unix
    // sockets only.
    let mut pids = session_pids(&prefix.0);
    assert!(pids.len() >= 6, "the session's processes: {pids:?}");
    pids.push(child.id());
    // The check sees a socket when there is one: this test's own.
    let probe = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let inet = inet_socket_inodes();
    let own = socket_inodes(std::process::id());
    assert!(
        own.iter().any(|i| inet.contains(i)),
        "the probe socket unseen"
    );
    drop(probe);
    for pid in &pids {
        let held: Vec<u64> = socket_inodes(*pid)
            .into_iter()
            .filter(|i| inet.contains(i))
            .collect();
        assert!(held.is_empty(), "pid {pid} holds network sockets {held:?}");
    }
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

/// SAF-DRV-1: the driver killed (SIGKILL) mid-session. Every other
/// process notices that the ticks stopped and ends on its own, the session
/// reports the driver's death and exits 1, the recording is finished and
/// reads, and nothing of the prefix is left behind.
#[test]
fn saf_drv_1_a_killed_driver_ends_every_process_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("drv.mcap");
    let prefix = TestPrefix::new("kd");
    let child = spawn_long_session(&prefix, &out);
    let driver = wait_for_driver(&prefix.0);
    std::thread::sleep(Duration::from_secs(1));
    let kill = Command::new("kill")
        .args(["-KILL", &driver.to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let o = child.wait_with_output().unwrap();
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    let s: Value = serde_json::from_str(&stdout(&o)).expect("the summary");
    for p in s["processes"].as_array().expect("processes") {
        let pid = p["pid"].as_u64().unwrap();
        assert!(!Path::new(&format!("/proc/{pid}")).exists(), "{p} runs");
        if p["name"] == "d2m2-driver" {
            assert_eq!(p["killed_by_signal"], 9, "{p}");
        } else {
            assert_eq!(p["exit_code"], 0, "{p}: ended on its own, cleanly");
            assert_eq!(p["killed_by_signal"], Value::Null, "{p}");
        }
    }
    assert!(err.contains("d2m2-driver"), "{err}");
    assert_eq!(s["iceoryx2_leftovers"], 0, "{s}");
    assert!(beatforce_files(&prefix.0).is_empty());
    let rec = beatforce_recording::Recording::read(&out).expect("the recording reads");
    assert!(rec.joint_states.len() > 100, "{}", rec.joint_states.len());
}

/// The pids of the processes started with `--prefix prefix`.
fn session_pids(prefix: &str) -> Vec<u32> {
    let Ok(procs) = std::fs::read_dir("/proc") else {
        return Vec::new();
    };
    let flag = format!("--prefix\0{prefix}\0");
    procs
        .flatten()
        .filter_map(|p| {
            let pid: u32 = p.file_name().to_str()?.parse().ok()?;
            let c = std::fs::read(p.path().join("cmdline")).ok()?;
            String::from_utf8_lossy(&c).contains(&flag).then_some(pid)
        })
        .collect()
}

/// The inodes of the sockets process `pid` holds open.
fn socket_inodes(pid: u32) -> Vec<u64> {
    let Ok(fds) = std::fs::read_dir(format!("/proc/{pid}/fd")) else {
        return Vec::new();
    };
    fds.flatten()
        .filter_map(|fd| {
            let link = std::fs::read_link(fd.path()).ok()?;
            let link = link.to_str()?;
            link.strip_prefix("socket:[")?
                .strip_suffix(']')?
                .parse()
                .ok()
        })
        .collect()
}

/// The inodes of every TCP, UDP and raw socket of this network namespace
/// (`/proc/net/{tcp,udp,raw}{,6}`: the inode is the tenth column).
fn inet_socket_inodes() -> BTreeSet<u64> {
    let mut inodes = BTreeSet::new();
    for table in ["tcp", "tcp6", "udp", "udp6", "raw", "raw6"] {
        let Ok(text) = std::fs::read_to_string(format!("/proc/net/{table}")) else {
            continue;
        };
        for line in text.lines().skip(1) {
            if let Some(i) = line.split_whitespace().nth(9).and_then(|v| v.parse().ok()) {
                inodes.insert(i);
            }
        }
    }
    inodes
}

/// A real-time session of the shipped defaults that runs until stopped,
/// its summary (`--json`) and log piped.
fn spawn_long_session(prefix: &TestPrefix, out: &Path) -> Child {
    Command::new(bin("beatforce"))
        .args([
            "session",
            "--json",
            "--duration",
            "600",
            "--prefix",
            &prefix.0,
        ])
        .arg("--out")
        .arg(out)
        .current_dir(workspace())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// Waits (at most 60 s) until the d2m2-driver of `prefix` runs; its pid.
fn wait_for_driver(prefix: &str) -> u32 {
    let end = Instant::now() + Duration::from_secs(60);
    loop {
        let found = session_pids(prefix).into_iter().find(|pid| {
            std::fs::read_to_string(format!("/proc/{pid}/comm"))
                .is_ok_and(|c| c.trim() == "d2m2-driver")
        });
        if let Some(pid) = found {
            return pid;
        }
        assert!(Instant::now() < end, "the session never started");
        std::thread::sleep(Duration::from_millis(100));
    }
}
