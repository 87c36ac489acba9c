//! The recorder under process faults (issue 7): the real `recorder` binary
//! and real publisher processes on a private iceoryx2 prefix, in real time.
//!
//! The publishers are this test executable started again as a child
//! ([`publisher_process`]): a process that publishes a numbered,
//! deterministic stream on one channel (and its heartbeat), so that the
//! test knows exactly what was published and can check the recording
//! sample by sample. It stops cleanly when a stop file appears, printing
//! `published N`, or dies when the test SIGKILLs it.
//!
//! * [`a_killed_recorder_leaves_a_file_that_recovers_a_gap_free_prefix`]:
//!   SIGKILL the recorder mid-session; the `.partial` it leaves reads with
//!   the recovery reader, holds whole chunks, and each channel is a
//!   gap-free prefix of what was published. A second recorder on the same
//!   path moves that file aside and records on.
//! * [`the_recorder_survives_a_killed_publisher_and_records_its_restart`]:
//!   SIGKILL one publisher and start it again; the recorder records the
//!   other with no loss, the killed one up to its death, then the restarted
//!   one from its first sample, and exits 0.
//!
//! Nothing here asserts timing: waits poll for a condition and only fail
//! after a generous timeout.

use beatforce_integration_tests::{TestPrefix, bin, stderr, stdout, workspace};
use beatforce_ipc::{
    Channel, ConsoleCommand, Heartbeat, JointState, ModeRequest, ProcessKind, ProcessState,
    Session, SessionConfig, Subscriber, SubscriberOptions, monotonic_now_ns,
};
use beatforce_recording::{Recording, aside_path, partial_path};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

/// The environment variable that turns this executable into a publisher.
const PUBLISHER_SPEC: &str = "BEATFORCE_FAULTS_PUBLISHER";
/// How long any wait may take before the test fails.
const PATIENCE: Duration = Duration::from_secs(60);
/// The step (and console counter) a restarted publisher starts from.
const RESTART_BASE: u64 = 1_000_000;

/// What a publisher process publishes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Stream {
    /// `d2m2/measured_js` every 2 ms, heartbeat as the driver (slower than
    /// the driver's 0.7 ms: the recorder's 512-sample buffers then cover
    /// ~1 s of a loaded machine not scheduling it).
    Joints,
    /// `console/setpoint_cp` every 3 ms, heartbeat as the console.
    Console,
}

impl Stream {
    fn name(self) -> &'static str {
        match self {
            Stream::Joints => "joints",
            Stream::Console => "console",
        }
    }
}

/// Joint state number `step`: its content is a function of the step.
fn joint_state(step: u64) -> JointState {
    let q = (step % 1000) as f64 * 1e-3;
    JointState::new(
        monotonic_now_ns(),
        step,
        [q, -q, 0.5 * q, 0.0, 1.0],
        [0.1; 5],
    )
}

/// The counter a console command carries.
fn console_counter(c: &ConsoleCommand) -> f64 {
    c.tip_setpoint_m[0] / 1e-7
}

fn console_command(n: u64) -> ConsoleCommand {
    ConsoleCommand::new(
        monotonic_now_ns(),
        [n as f64 * 1e-7, 0.0, 0.05],
        [0.0, 0.0, 1.5],
        ModeRequest::Force,
        true,
        false,
    )
}

/// Not a test: the body of the publisher processes the tests start (with
/// `BEATFORCE_FAULTS_PUBLISHER=prefix,stream,base,stop_file`); without the
/// variable it returns at once.
#[test]
fn publisher_process() {
    let Ok(spec) = std::env::var(PUBLISHER_SPEC) else {
        return;
    };
    let parts: Vec<&str> = spec.splitn(4, ',').collect();
    let [prefix, stream, base, stop] = parts[..] else {
        panic!("bad {PUBLISHER_SPEC}: {spec}");
    };
    let base: u64 = base.parse().unwrap();
    let stop = Path::new(stop);
    let session = Session::open(&SessionConfig::new(prefix).node_name("faults-publisher")).unwrap();
    let (kind, period) = match stream {
        "joints" => (ProcessKind::D2m2Driver, Duration::from_millis(2)),
        _ => (ProcessKind::Console, Duration::from_millis(3)),
    };
    let mut hb = session.heartbeat_publisher(kind).unwrap();
    let mut js = (stream == "joints").then(|| {
        session
            .publisher::<JointState>(Channel::D2m2MeasuredJs)
            .unwrap()
    });
    let mut cc = (stream != "joints").then(|| {
        session
            .publisher::<ConsoleCommand>(Channel::ConsoleSetpointCp)
            .unwrap()
    });
    hb.beat(monotonic_now_ns(), ProcessState::Running).unwrap();
    let mut i = 0u64;
    loop {
        if i.is_multiple_of(50) && stop.exists() {
            break;
        }
        if let Some(p) = js.as_mut() {
            p.send(&joint_state(base + i)).unwrap();
        }
        if let Some(p) = cc.as_mut() {
            p.send(&console_command(base + i)).unwrap();
        }
        if i % 100 == 99 {
            hb.beat(monotonic_now_ns(), ProcessState::Running).unwrap();
        }
        std::thread::sleep(period);
        i += 1;
    }
    hb.beat(monotonic_now_ns(), ProcessState::Stopping).unwrap();
    let sent = js.map_or(0, |p| p.sent()) + cc.map_or(0, |p| p.sent());
    // On a line of its own: the harness prints around it.
    println!("\npublished {sent}");
}

/// Every process a test started: killed (if still running) when dropped.
#[derive(Default)]
struct Children(Vec<Child>);

impl Children {
    fn push(&mut self, c: Child) -> u32 {
        let pid = c.id();
        self.0.push(c);
        pid
    }

    fn take(&mut self, pid: u32) -> Child {
        let i = self.0.iter().position(|c| c.id() == pid).expect("a child");
        self.0.remove(i)
    }

    fn sigkill(&mut self, pid: u32) {
        let mut c = self.take(pid);
        c.kill().unwrap();
        let status = c.wait().unwrap();
        assert_eq!(status.code(), None, "killed by a signal");
    }
}

impl Drop for Children {
    fn drop(&mut self) {
        for c in &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

fn start_publisher(prefix: &str, stream: Stream, base: u64, stop: &Path) -> Child {
    Command::new(std::env::current_exe().unwrap())
        .args([
            "--exact",
            "publisher_process",
            "--nocapture",
            "--test-threads=1",
        ])
        .env(
            PUBLISHER_SPEC,
            format!("{prefix},{},{base},{}", stream.name(), stop.display()),
        )
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start a publisher")
}

fn start_recorder(prefix: &str, out: &Path) -> Child {
    Command::new(bin("recorder"))
        .args(["--scenario", "paper-fig6", "--prefix", prefix])
        .arg("--out")
        .arg(out)
        .current_dir(workspace())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start the recorder")
}

/// Waits for the `Running` heartbeat of the recorder `pid` on `beats` (the
/// recorder's heartbeat channel, subscribed before any recorder started).
fn wait_recorder_running(beats: &mut Subscriber<Heartbeat>, pid: u32) {
    let deadline = Instant::now() + PATIENCE;
    while Instant::now() < deadline {
        let _ = beats.wait_until(Instant::now() + Duration::from_millis(50));
        while let Some(b) = beats.try_receive(monotonic_now_ns()).unwrap() {
            if b.pid == pid && b.state() == Some(ProcessState::Running) {
                return;
            }
        }
    }
    panic!("no Running heartbeat from the recorder {pid}");
}

/// Polls the recorder's unfinished file until `done` holds for what it
/// recovers.
fn wait_recorded(partial: &Path, what: &str, done: impl Fn(&Recording) -> bool) -> Recording {
    let deadline = Instant::now() + PATIENCE;
    loop {
        if let Ok((rec, _)) = Recording::read_recovered(partial)
            && done(&rec)
        {
            return rec;
        }
        assert!(Instant::now() < deadline, "waited in vain for {what}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// Waits for `child` to exit: its output.
fn wait_exit(child: Child, what: &str) -> Output {
    let pid = child.id();
    let deadline = Instant::now() + PATIENCE;
    let mut child = child;
    loop {
        if child.try_wait().unwrap().is_some() {
            return child.wait_with_output().unwrap();
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            panic!("{what} ({pid}) did not exit");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The `published N` line of a publisher that stopped cleanly.
fn published(o: &Output) -> u64 {
    assert!(o.status.success(), "publisher: {}", stderr(o));
    stdout(o)
        .lines()
        .find_map(|l| l.trim().strip_prefix("published "))
        .and_then(|n| n.trim().parse().ok())
        .unwrap_or_else(|| panic!("no `published N` line: {}", stdout(o)))
}

fn sigint(pid: u32) {
    let s = Command::new("kill")
        .args(["-INT", &pid.to_string()])
        .status()
        .unwrap();
    assert!(s.success());
}

/// The recorder's one-line report.
fn report(o: &Output) -> Value {
    assert_eq!(o.status.code(), Some(0), "recorder: {}", stderr(o));
    let text = stdout(o);
    assert_eq!(text.lines().count(), 1, "{text}");
    serde_json::from_str(&text).unwrap()
}

/// Splits joint states into publisher streams (a `seq` that does not rise
/// starts a new one) and checks each: `seq` 1, 2, 3, … with no gap (from
/// `first_seq` for the first stream), steps consecutive, content as
/// published. The streams' first steps.
fn joint_streams(js: &[JointState], first_seq: Option<u64>) -> Vec<(u64, usize)> {
    let mut streams: Vec<(u64, usize)> = Vec::new();
    let mut prev: Option<&JointState> = None;
    for m in js {
        let continues = prev.is_some_and(|p| m.stamp.seq > p.stamp.seq);
        if continues {
            let p = prev.unwrap();
            assert_eq!(
                m.stamp.seq,
                p.stamp.seq + 1,
                "gap after seq {}",
                p.stamp.seq
            );
            assert_eq!(m.step, p.step + 1, "step gap after {}", p.step);
            streams.last_mut().unwrap().1 += 1;
        } else {
            let want = if streams.is_empty() {
                first_seq
            } else {
                Some(1)
            };
            if let Some(want) = want {
                assert_eq!(m.stamp.seq, want, "first seq of stream {}", streams.len());
            }
            streams.push((m.step, 1));
        }
        let mut expect = joint_state(m.step);
        expect.stamp = m.stamp;
        assert_eq!(
            format!("{m:?}"),
            format!("{expect:?}"),
            "content of step {}",
            m.step
        );
        prev = Some(m);
    }
    streams
}

/// As [`joint_streams`] for console commands (the counter in the setpoint).
fn console_streams(cc: &[ConsoleCommand]) -> Vec<(u64, usize)> {
    let mut streams: Vec<(u64, usize)> = Vec::new();
    let mut prev: Option<&ConsoleCommand> = None;
    for m in cc {
        let n = console_counter(m).round() as u64;
        let mut expect = console_command(n);
        expect.stamp = m.stamp;
        assert_eq!(
            format!("{m:?}"),
            format!("{expect:?}"),
            "content of command {n}"
        );
        match prev {
            Some(p) if m.stamp.seq > p.stamp.seq => {
                assert_eq!(
                    m.stamp.seq,
                    p.stamp.seq + 1,
                    "gap after seq {}",
                    p.stamp.seq
                );
                assert_eq!(n, console_counter(p).round() as u64 + 1);
                streams.last_mut().unwrap().1 += 1;
            }
            _ => {
                assert_eq!(m.stamp.seq, 1, "a stream starts at seq 1");
                streams.push((n, 1));
            }
        }
        prev = Some(m);
    }
    streams
}

/// A test's prefix, files and its subscriber of the recorder's heartbeat
/// (dropped before the prefix's files are removed: fields drop in order).
struct Setup {
    beats: Subscriber<Heartbeat>,
    out: PathBuf,
    stop: PathBuf,
    _dir: tempfile::TempDir,
    prefix: TestPrefix,
}

fn setup(tag: &str) -> Setup {
    let prefix = TestPrefix::new(tag);
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("session.mcap");
    let stop = dir.path().join("stop");
    let session =
        Session::open(&SessionConfig::new(prefix.0.as_str()).node_name("faults-test")).unwrap();
    let own = Channel::Heartbeat(ProcessKind::Recorder);
    let beats = session
        .subscriber::<Heartbeat>(own, SubscriberOptions::recorder(own))
        .unwrap();
    Setup {
        prefix,
        out,
        stop,
        _dir: dir,
        beats,
    }
}

#[test]
fn a_killed_recorder_leaves_a_file_that_recovers_a_gap_free_prefix() {
    let mut s = setup("rkill");
    let prefix = s.prefix.0.as_str();
    let mut kids = Children::default();
    let rec1 = kids.push(start_recorder(prefix, &s.out));
    wait_recorder_running(&mut s.beats, rec1);
    let joints = kids.push(start_publisher(prefix, Stream::Joints, 0, &s.stop));
    let console = kids.push(start_publisher(prefix, Stream::Console, 0, &s.stop));
    // Several chunks of both streams in the file, then a kill at whatever
    // instant the recorder is at.
    let partial = partial_path(&s.out);
    wait_recorded(&partial, "chunks of both streams", |r| {
        r.joint_states.len() >= 600 && r.console_commands.len() >= 300
    });
    kids.sigkill(rec1);

    let killed = std::fs::read(&partial).unwrap();
    assert!(Recording::read(&partial).is_err(), "not a finished file");
    let (rec, rep) = Recording::read_recovered(&partial).unwrap();
    eprintln!(
        "killed recorder: {} bytes, recovered {} chunks, {} messages ({} joint states, {} console commands), {} bytes discarded: {:?}",
        killed.len(),
        rep.chunks_read,
        rep.messages_read,
        rec.joint_states.len(),
        rec.console_commands.len(),
        rep.bytes_discarded,
        rep.reason
    );
    assert!(!rep.complete);
    assert!(rep.chunks_read >= 2, "{rep:?}");
    assert!(rec.joint_states.len() >= 600 && rec.console_commands.len() >= 300);
    // Each channel: one stream from the first sample published, no gap.
    assert_eq!(
        joint_streams(&rec.joint_states, Some(1)),
        [(0, rec.joint_states.len())]
    );
    assert_eq!(
        console_streams(&rec.console_commands),
        [(0, rec.console_commands.len())]
    );
    assert!(!rec.heartbeats_of(ProcessKind::Recorder).is_empty());
    assert_eq!(rec.meta.prefix, prefix);

    // A recorder started again on the same path keeps that file (moved
    // aside, byte for byte) and records on.
    let rec2 = kids.push(start_recorder(prefix, &s.out));
    wait_recorder_running(&mut s.beats, rec2);
    let aside = aside_path(&s.out, 1);
    assert_eq!(std::fs::read(&aside).unwrap(), killed);
    let first_part = rec.joint_states.len();
    wait_recorded(&partial, "the second recorder's chunks", |r| {
        r.joint_states.len() >= 300
    });
    std::fs::write(&s.stop, b"").unwrap();
    let n_joints = published(&wait_exit(kids.take(joints), "joints publisher"));
    let n_console = published(&wait_exit(kids.take(console), "console publisher"));
    sigint(rec2);
    let r = report(&wait_exit(kids.take(rec2), "second recorder"));
    assert_eq!(
        r["details"]["moved_aside"],
        aside.display().to_string().as_str()
    );
    for ch in ["d2m2/measured_js", "console/setpoint_cp"] {
        assert_eq!(r["received"][ch]["lost"], 0, "{ch}: {r}");
        assert_eq!(r["received"][ch]["rejected"], 0, "{ch}: {r}");
        // It joined streams already under way.
        assert!(
            r["details"]["channels"][ch]["missed_at_join"]
                .as_u64()
                .unwrap()
                > 0
        );
    }
    // The second file: the rest of each stream, to its last sample.
    let second = Recording::read(&s.out).unwrap();
    let streams = joint_streams(&second.joint_states, None);
    assert_eq!(streams.len(), 1, "{streams:?}");
    let (from, len) = streams[0];
    assert!(from as usize >= first_part);
    assert_eq!(
        from + len as u64,
        n_joints,
        "to the last joint state published"
    );
    let last = second.console_commands.last().unwrap();
    assert_eq!(console_counter(last).round() as u64 + 1, n_console);
    assert_eq!(r["details"]["recorded"]["d2m2/measured_js"], len);
}

#[test]
fn the_recorder_survives_a_killed_publisher_and_records_its_restart() {
    let mut s = setup("pkill");
    let prefix = s.prefix.0.as_str();
    let mut kids = Children::default();
    let recorder = kids.push(start_recorder(prefix, &s.out));
    wait_recorder_running(&mut s.beats, recorder);
    let joints = kids.push(start_publisher(prefix, Stream::Joints, 0, &s.stop));
    let console = kids.push(start_publisher(prefix, Stream::Console, 0, &s.stop));
    let partial = partial_path(&s.out);
    wait_recorded(&partial, "the console's first chunks", |r| {
        r.console_commands.len() >= 200
    });
    kids.sigkill(console);
    // The recorder records on: more joint states after the console's death.
    let at_kill = wait_recorded(&partial, "joint states", |_| true)
        .joint_states
        .len();
    wait_recorded(&partial, "joint states after the kill", |r| {
        r.joint_states.len() >= at_kill + 500
    });
    // The console comes back: a new process, a new publisher, seq from 1.
    let console2 = kids.push(start_publisher(
        prefix,
        Stream::Console,
        RESTART_BASE,
        &s.stop,
    ));
    wait_recorded(&partial, "the restarted console", |r| {
        r.console_commands
            .iter()
            .filter(|c| console_counter(c) >= RESTART_BASE as f64)
            .count()
            >= 200
    });
    std::fs::write(&s.stop, b"").unwrap();
    let n_joints = published(&wait_exit(kids.take(joints), "joints publisher"));
    let n_console2 = published(&wait_exit(kids.take(console2), "restarted console"));
    sigint(recorder);
    let r = report(&wait_exit(kids.take(recorder), "recorder"));
    eprintln!("recorder report: {r}");

    // The survivor: every sample, none lost.
    let js = &r["received"]["d2m2/measured_js"];
    assert_eq!(js["lost"], 0, "{r}");
    assert_eq!(js["accepted"], n_joints, "{r}");
    assert_eq!(r["details"]["recorded"]["d2m2/measured_js"], n_joints);
    // The killed and restarted console: two streams, no loss counted.
    let cc = &r["received"]["console/setpoint_cp"];
    assert_eq!(cc["lost"], 0, "{r}");
    assert_eq!(cc["rejected"], 0, "{r}");
    let ch = &r["details"]["channels"]["console/setpoint_cp"];
    assert_eq!(ch["publishers"], 2, "{r}");
    assert_eq!(ch["missed_at_join"], 0, "{r}");
    assert!(ch["publishers_left"].as_u64().unwrap() >= 1, "{r}");
    // Who ended how.
    let procs = r["details"]["processes"].as_array().unwrap();
    let end_of = |pid: u32| {
        procs
            .iter()
            .find(|p| p["pid"] == pid)
            .map(|p| p["end"].as_str().unwrap().to_owned())
    };
    assert_eq!(end_of(console).as_deref(), Some("died"), "{r}");
    assert_eq!(end_of(console2).as_deref(), Some("stopped"), "{r}");
    assert_eq!(end_of(joints).as_deref(), Some("stopped"), "{r}");

    // The file: the survivor whole; the console up to its death, then the
    // restarted console from its first sample to its last.
    let rec = Recording::read(&s.out).unwrap();
    assert_eq!(
        joint_streams(&rec.joint_states, Some(1)),
        [(0, n_joints as usize)]
    );
    let streams = console_streams(&rec.console_commands);
    assert_eq!(streams.len(), 2, "{streams:?}");
    assert_eq!(streams[0].0, 0);
    assert!(streams[0].1 >= 200);
    assert_eq!(streams[1], (RESTART_BASE, n_console2 as usize));
    assert_eq!(
        cc["accepted"].as_u64().unwrap(),
        (streams[0].1 + streams[1].1) as u64
    );
}
