//! `beatforce faults`: process-level fault injection on real sessions.
//!
//! Each run is a real-time `beatforce session` (`config/faults.toml` names
//! its session file: the console contact task holding 2 N on the beating
//! heart, on the heart estimator's output) into which one fault is injected
//! at a random instant of the contact phase, the kinds taken in turn:
//!
//! | kind | what | expected reaction |
//! |---|---|---|
//! | `kill-<p>` | SIGKILL process `p` | controller: driver hold within 4 periods, disable after 30 ms (brakes); estimator, tracker: heart motion lost → Retract, restarted; console: Hold, restarted; recorder: file stays `.partial`, readable up to its last chunk |
//! | `freeze-<p>` | SIGSTOP `p` for 5–300 ms, then SIGCONT | as above while frozen, then back |
//! | `chaos-torque` | the controller killed, hostile torque commands on `d2m2/servo_jf` (NaN, ±inf, 1e9 N·m, stale, repeated and reversed sequence numbers) | rejected on receive; hold, disable |
//! | `chaos-console` | the console killed, hostile console commands (NaN, 1e6 N, invalid flags, stale) | rejected; console stale → Hold |
//! | `chaos-estimate` | the estimator killed, hostile estimates (NaN, 1e9 m/s², invalid flags, stale) | rejected; heart motion lost → Retract |
//! | `overload` | every core busy for 0.2–1.5 s | deadline misses ride on repeat and hold |
//!
//! (`p` ∈ controller, estimator, tracker, console, recorder.) Chaos runs
//! restart nothing (`session --no-restart`), so the hostile publisher can
//! take the dead one's place (every channel allows one publisher).
//!
//! What is measured, per run: the largest *true* contact force (the
//! driver's plant truth), the time from the fault to the driver's first
//! tick on the hold torque or its disable, whichever comes first
//! (`reaction_ms`; both instants CLOCK_MONOTONIC), the longest time from
//! the controller's last command to a hold (`hold_reaction_ms_max`: up to
//! a period longer, the command preceding the fault), samples lost by
//! the recorder on the channels of processes that were not faulted
//! (published − recorded), the recording's readability, the session's
//! files (none readable or writable by group or others while it runs, none
//! left after). A violation is a true force above `force_limit_n`, a
//! controller fault without a hold or with a reaction above
//! `max_reaction_ms` (unless the robot was already disabled before the
//! fault: `disabled_before_fault`, counted in `runs_disabled_before_fault`,
//! the watchdog's answer to a stall of the machine), a lost sample, an
//! unreadable recording, an exposed or leftover file, or a session that
//! could not run.
//!
//! Deterministic choice of instants and parameters for a `--seed`; the
//! session itself runs in real time, so its figures vary from run to run.

use anyhow::{Context, Result, bail};
use beatforce_app::{check_range, parse_toml, read_toml};
use beatforce_ipc::{
    Channel, ConsoleCommand, HeartEstimate, JointState, JointTorqueCommand, Message, ModeRequest,
    Publisher, Subscriber, SubscriberOptions, monotonic_now_ns,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Deserialize;
use serde_json::{Value, json};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

#[derive(clap::Args)]
pub struct Args {
    /// Fault campaign settings (TOML).
    #[arg(long, default_value = "config/faults.toml", value_name = "PATH")]
    pub config: PathBuf,
    /// Sessions to run, one fault each (the kinds in turn).
    #[arg(long, default_value_t = 24)]
    pub runs: u32,
    /// Seed of the fault instants and parameters.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Keep every run's recording and log in this directory (default: a
    /// temporary directory, removed at the end).
    #[arg(long, value_name = "DIR")]
    pub keep: Option<PathBuf>,
    /// Print exactly one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
}

/// `config/faults.toml`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct FaultsFile {
    session: PathBuf,
    window_s: [f64; 2],
    freeze_ms: [f64; 2],
    overload_ms: [f64; 2],
    chaos_ms: f64,
    kinds: Vec<String>,
    force_limit_n: f64,
    max_reaction_ms: f64,
}

const KINDS: [&str; 15] = [
    "kill-controller",
    "freeze-controller",
    "chaos-torque",
    "kill-estimator",
    "freeze-estimator",
    "chaos-estimate",
    "kill-tracker",
    "freeze-tracker",
    "kill-console",
    "freeze-console",
    "chaos-console",
    "kill-recorder",
    "freeze-recorder",
    "overload",
    "none",
];

impl FaultsFile {
    fn parse(text: &str, file: &str) -> Result<Self> {
        let f: Self = parse_toml(text, file)?;
        let range = |key: &str, r: [f64; 2], lo: f64, hi: f64| -> Result<()> {
            check_range(file, key, r[0], lo, hi)?;
            check_range(file, key, r[1], lo, hi)?;
            if r[0] > r[1] {
                bail!("{file}: {key} = {r:?}: the first must not exceed the second");
            }
            Ok(())
        };
        range("window_s", f.window_s, 0.0, 3600.0)?;
        range("freeze_ms", f.freeze_ms, 0.0, 10_000.0)?;
        range("overload_ms", f.overload_ms, 0.0, 60_000.0)?;
        check_range(file, "chaos_ms", f.chaos_ms, 0.0, 10_000.0)?;
        check_range(file, "force_limit_n", f.force_limit_n, 0.0, 100.0)?;
        check_range(file, "max_reaction_ms", f.max_reaction_ms, 0.0, 1000.0)?;
        if f.kinds.is_empty() {
            bail!("{file}: kinds: empty");
        }
        for k in &f.kinds {
            if !KINDS.contains(&k.as_str()) {
                bail!("{file}: kinds: {k:?}: allowed {}", KINDS.join(", "));
            }
        }
        Ok(f)
    }
}

/// The binary a fault targets.
fn target_binary(kind: &str) -> Option<&'static str> {
    let p = kind.split_once('-').map(|(_, p)| p)?;
    Some(match p {
        "controller" | "torque" => "force-controller",
        "estimator" | "estimate" => "heart-estimator",
        "tracker" => "davinci-tracker",
        "console" => "console",
        "recorder" => "recorder",
        _ => return None,
    })
}

/// The process that publishes a channel (by the session's plan).
fn publisher_of(channel: &str) -> &'static str {
    match channel.split('/').next().unwrap_or("") {
        "d2m2" if channel == "d2m2/servo_jf" => "force-controller",
        "d2m2" | "d2m2_driver" => "d2m2-driver",
        "heart" if channel == "heart/estimate" => "heart-estimator",
        "heart" => "d2m2-driver",
        "heart_estimator" => "heart-estimator",
        "davinci" | "davinci_tracker" => "davinci-tracker",
        "console" => "console",
        "controller" | "force_controller" => "force-controller",
        "recorder" => "recorder",
        _ => "",
    }
}

/// The pid of `binary` running with `--prefix prefix`, from /proc.
fn find_pid(binary: &str, prefix: &str) -> Option<i32> {
    for e in std::fs::read_dir("/proc").ok()?.flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<i32>() else {
            continue;
        };
        let Ok(raw) = std::fs::read(e.path().join("cmdline")) else {
            continue;
        };
        let argv: Vec<&[u8]> = raw.split(|b| *b == 0).collect();
        let name_ok = argv
            .first()
            .and_then(|a| Path::new(std::str::from_utf8(a).ok()?).file_name())
            .is_some_and(|n| n == binary);
        let prefix_ok = argv
            .windows(2)
            .any(|w| w[0] == b"--prefix" && w[1] == prefix.as_bytes());
        if name_ok && prefix_ok {
            return Some(pid);
        }
    }
    None
}

fn signal(pid: i32, sig: libc::c_int) {
    // SAFETY: kill(2) on a pid found by name and prefix; no memory involved.
    unsafe {
        libc::kill(pid, sig);
    }
}

/// One run's plan.
#[derive(Debug, Clone)]
struct Plan {
    kind: String,
    at_s: f64,
    param_ms: f64,
}

/// What an injection did.
#[derive(Debug, Default)]
struct Injected {
    done: bool,
    /// CLOCK_MONOTONIC instant of the fault (the signal, the chaos
    /// publisher's kill, the overload's start), ns.
    at_ns: u64,
    note: String,
    exposed: Vec<String>,
    chaos_sent: u64,
}

/// Hostile variants of a message, cycled through by the chaos publisher.
fn hostile_torque(k: u64, step: u64, now_ns: u64, seq: u64) -> JointTorqueCommand {
    let mut c = JointTorqueCommand::new(now_ns, step, [0.0; 5]);
    c.stamp.seq = seq;
    match k % 7 {
        0 => c.tau_nm = [f64::NAN; 5],
        1 => c.tau_nm = [f64::INFINITY, 0.0, f64::NEG_INFINITY, 0.0, 0.0],
        2 => c.tau_nm = [1e9; 5],
        3 => c.stamp.capture_ns = now_ns.saturating_sub(1_000_000_000),
        4 => c.stamp.seq = 1, // repeated / reversed
        5 => c.stamp.seq = seq.saturating_sub(10),
        _ => c.stamp.capture_ns = now_ns + 1_000_000_000,
    }
    c
}

fn hostile_console(k: u64, now_ns: u64, seq: u64) -> ConsoleCommand {
    let mut c = ConsoleCommand::new(
        now_ns,
        [0.0; 3],
        [0.0, 0.0, 2.0],
        ModeRequest::Force,
        true,
        false,
    );
    c.stamp.seq = seq;
    match k % 6 {
        0 => c.tip_setpoint_m = [f64::NAN; 3],
        1 => c.desired_force_n = [0.0, 0.0, 1e6],
        2 => c.deadman = 7,
        3 => c.mode_request = 99,
        4 => c.stamp.capture_ns = now_ns.saturating_sub(1_000_000_000),
        _ => c.stamp.seq = 1,
    }
    c
}

fn hostile_estimate(k: u64, now_ns: u64, seq: u64) -> HeartEstimate {
    let mut e = HeartEstimate::new(now_ns, [0.0; 3], [0.0; 3], [0.0; 3], 1e-4, 0, true, false);
    e.stamp.seq = seq;
    match k % 6 {
        0 => e.x_m = [f64::NAN; 3],
        1 => e.xdd_m_s2 = [1e9; 3],
        2 => e.converged = 5,
        3 => e.position_std_m = -1.0,
        4 => e.stamp.capture_ns = now_ns.saturating_sub(1_000_000_000),
        _ => e.heart_rate_hz = f64::INFINITY,
    }
    e
}

/// Takes the dead publisher's place on `channel` (cleaning the dead nodes
/// first) and sends `make(k, step, now_ns, seq)` every 0.7 ms for
/// `duration`; returns the samples sent.
fn chaos<T: Message>(
    prefix: &str,
    channel: Channel,
    duration: Duration,
    make: impl Fn(u64, u64, u64, u64) -> T,
) -> Result<u64> {
    let session = beatforce_app::open_session(prefix, "chaos", false)?;
    let mut js: Subscriber<JointState> =
        session.subscriber(Channel::D2m2MeasuredJs, SubscriberOptions::new())?;
    let give_up = Instant::now() + Duration::from_secs(2);
    let mut publisher: Publisher<T> = loop {
        let _ = session.cleanup_dead_nodes();
        match session.publisher::<T>(channel) {
            Ok(p) => break p,
            Err(e) if Instant::now() >= give_up => {
                bail!("chaos: cannot publish on {}: {e}", channel.name())
            }
            Err(_) => std::thread::sleep(Duration::from_millis(10)),
        }
    };
    let end = Instant::now() + duration;
    let (mut k, mut step, mut seq) = (0u64, 0u64, 100u64);
    while Instant::now() < end {
        if let Ok(Some(s)) = js.receive_latest(monotonic_now_ns()) {
            step = s.step;
        }
        let msg = make(k, step, monotonic_now_ns(), seq);
        publisher
            .send_raw(&msg)
            .with_context(|| format!("chaos on {}", channel.name()))?;
        k += 1;
        seq += 1;
        std::thread::sleep(Duration::from_micros(700));
    }
    Ok(k)
}

/// Every core busy for `duration`.
fn overload(duration: Duration) {
    let cores = std::thread::available_parallelism().map_or(2, |n| n.get());
    let end = Instant::now() + duration;
    let workers: Vec<_> = (0..cores)
        .map(|_| {
            std::thread::spawn(move || {
                let mut x = 0u64;
                while Instant::now() < end {
                    for i in 0..10_000u64 {
                        x = x.wrapping_mul(6364136223846793005).wrapping_add(i);
                    }
                    std::hint::black_box(x);
                }
            })
        })
        .collect();
    for w in workers {
        let _ = w.join();
    }
}

/// Injects `plan` into the session of `prefix`.
fn inject(plan: &Plan, prefix: &str, cfg: &FaultsFile) -> Result<Injected> {
    let mut out = Injected::default();
    let ms = Duration::from_secs_f64(plan.param_ms / 1e3);
    let target = target_binary(&plan.kind);
    let pid = match target {
        Some(b) => match find_pid(b, prefix) {
            Some(p) => Some(p),
            None => {
                out.note = format!("{b} not running");
                return Ok(out);
            }
        },
        None => None,
    };
    let chaos_for = Duration::from_secs_f64(cfg.chaos_ms / 1e3);
    out.at_ns = beatforce_ipc::monotonic_now_ns();
    match (plan.kind.split('-').next().unwrap_or(""), pid) {
        ("kill", Some(p)) => signal(p, libc::SIGKILL),
        ("freeze", Some(p)) => {
            signal(p, libc::SIGSTOP);
            out.exposed = exposed(prefix);
            std::thread::sleep(ms);
            signal(p, libc::SIGCONT);
        }
        ("chaos", Some(p)) => {
            signal(p, libc::SIGKILL);
            std::thread::sleep(Duration::from_millis(5));
            out.chaos_sent = match plan.kind.as_str() {
                "chaos-torque" => chaos(prefix, Channel::D2m2ServoJf, chaos_for, hostile_torque)?,
                "chaos-console" => chaos(
                    prefix,
                    Channel::ConsoleSetpointCp,
                    chaos_for,
                    |k, _, t, s| hostile_console(k, t, s),
                )?,
                _ => chaos(prefix, Channel::HeartEstimate, chaos_for, |k, _, t, s| {
                    hostile_estimate(k, t, s)
                })?,
            };
        }
        ("overload", _) => overload(ms),
        ("none", _) => {}
        _ => bail!("unknown fault kind {}", plan.kind),
    }
    out.done = plan.kind != "none";
    if out.exposed.is_empty() {
        out.exposed = exposed(prefix);
    }
    Ok(out)
}

fn exposed(prefix: &str) -> Vec<String> {
    beatforce_ipc::exposed_session_files(prefix, None)
        .into_iter()
        .map(|(p, m)| format!("{} ({m:o})", p.display()))
        .collect()
}

/// One run: the session, the fault, the verdict.
fn run_one(
    i: u32,
    plan: &Plan,
    cfg: &FaultsFile,
    dir: &Path,
    violations: &mut Vec<Value>,
) -> Result<Value> {
    let prefix = format!("flt{}_{i}", std::process::id());
    let out = dir.join(format!("run-{i:04}.mcap"));
    let log = std::fs::File::create(dir.join(format!("run-{i:04}.log")))?;
    let me = std::env::current_exe().context("cannot locate the beatforce executable")?;
    let mut cmd = Command::new(me);
    cmd.arg("session")
        .arg("--config")
        .arg(&cfg.session)
        .args(["--prefix", &prefix, "--json", "--out"])
        .arg(&out)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::from(log));
    if plan.kind.starts_with("chaos") {
        cmd.arg("--no-restart");
    }
    let mut child = cmd.spawn().context("cannot start beatforce session")?;
    // The session's time starts with the driver.
    let started = Instant::now() + Duration::from_secs(60);
    let t0 = loop {
        if find_pid("d2m2-driver", &prefix).is_some() {
            break Instant::now();
        }
        if child.try_wait()?.is_some() || Instant::now() >= started {
            break Instant::now();
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    let at = t0 + Duration::from_secs_f64(plan.at_s);
    if let Some(d) = at.checked_duration_since(Instant::now()) {
        std::thread::sleep(d);
    }
    let injected = inject(plan, &prefix, cfg);
    let output = child.wait_with_output().context("wait for the session")?;
    let leftovers = beatforce_ipc::session_files(&prefix, None);
    beatforce_ipc::remove_session_files(&prefix, None);
    let injected = injected?;
    let code = output.status.code();
    let s: Value = serde_json::from_slice(&output.stdout).unwrap_or(Value::Null);

    let mut flag = |what: &str, value: Value, limit: Value| {
        violations.push(json!({
            "run": i, "kind": plan.kind, "t_s": plan.at_s,
            "what": what, "value": value, "limit": limit,
        }));
    };
    if s.is_null() || code == Some(2) || code.is_none() {
        flag("session did not run", json!(code), json!("exit 0 or 1"));
    }
    let peak = s["force"]["peak_force_n"].as_f64();
    match peak {
        Some(f) if f > cfg.force_limit_n => {
            flag("true contact force", json!(f), json!(cfg.force_limit_n))
        }
        None if !s.is_null() => flag("no driver report", Value::Null, Value::Null),
        _ => {}
    }
    // The reaction: from the fault to the driver's first tick on the hold
    // torque (or to the disable, if that came first), both CLOCK_MONOTONIC.
    let after_last_command = s["control"]["hold_reaction_ms_max"].as_f64();
    let disabled_ns = s["control"]["disabled_at_ns"].as_u64();
    let hold_ns = s["control"]["hold_onsets_ns"]
        .as_array()
        .into_iter()
        .flatten()
        .filter_map(Value::as_u64)
        .find(|&t| t >= injected.at_ns);
    let safe_ns = [hold_ns, disabled_ns.filter(|&d| d >= injected.at_ns)]
        .into_iter()
        .flatten()
        .min();
    let reaction = safe_ns.map(|t| (t - injected.at_ns) as f64 * 1e-6);
    // Disabled before the fault (the watchdog tripped on a stall of the
    // machine): already in the final safe state, nothing to react to.
    let disabled_before = injected.done && disabled_ns.is_some_and(|d| d < injected.at_ns);
    let controller_fault =
        injected.done && matches!(target_binary(&plan.kind), Some("force-controller"));
    if controller_fault && !disabled_before {
        match reaction {
            Some(r) if r > cfg.max_reaction_ms => flag(
                "reaction to a dead or frozen controller (fault to hold), ms",
                json!(r),
                json!(cfg.max_reaction_ms),
            ),
            None if plan.kind != "freeze-controller" || plan.param_ms > 3.0 => flag(
                "no hold after the controller stopped",
                Value::Null,
                Value::Null,
            ),
            _ => {}
        }
    }
    // Samples lost by the recorder on the channels of the processes left
    // alone (the recorder itself not faulted).
    let faulted = if injected.done {
        target_binary(&plan.kind)
    } else {
        None
    };
    let mut lost = 0u64;
    if faulted != Some("recorder") {
        for (name, c) in s["recording"]["channels"].as_object().into_iter().flatten() {
            if Some(publisher_of(name)) == faulted || publisher_of(name).is_empty() {
                continue;
            }
            // A restarted process published on its channels twice; the
            // session counts the last instance only: compare the recorded
            // count with at least the published one.
            let (p, r) = (c["published"].as_u64(), c["recorded"].as_u64());
            if let (Some(p), Some(r)) = (p, r) {
                lost += p.saturating_sub(r);
            }
        }
        if lost > 0 {
            flag("samples lost by the recorder", json!(lost), json!(0));
        }
        if !s.is_null()
            && let Err(e) = beatforce_recording::Recording::read(&out)
        {
            let why = beatforce_app::one_line(&e.into());
            flag("recording unreadable", json!(why), Value::Null);
        }
    }
    if !injected.exposed.is_empty() {
        flag(
            "files readable or writable by others",
            json!(injected.exposed),
            json!([]),
        );
    }
    if !leftovers.is_empty() {
        flag(
            "files left after the session",
            json!(leftovers.len()),
            json!(0),
        );
    }
    Ok(json!({
        "run": i,
        "kind": plan.kind,
        "at_s": plan.at_s,
        "param_ms": plan.param_ms,
        "injected": injected.done,
        "note": injected.note,
        "chaos_sent": injected.chaos_sent,
        "session_exit": code,
        "peak_force_n": peak,
        "reaction_ms": reaction,
        "hold_reaction_ms_max": after_last_command,
        "disabled_before_fault": disabled_before,
        "hold_episodes": s["control"]["hold_episodes"],
        "disabled_at_step": s["control"]["disabled_at_step"],
        "deadline_misses": s["control"]["deadline_misses"],
        "samples_lost": lost,
        "transitions": s["contact"]["transitions"],
    }))
}

pub fn run(args: Args) -> Result<()> {
    let cfg = read_toml(&args.config, FaultsFile::parse)?;
    if args.runs == 0 || args.runs > 100_000 {
        bail!("--runs {}: out of range [1, 100000]", args.runs);
    }
    if !cfg.session.is_file() {
        bail!(
            "{}: session = {}: no such file",
            args.config.display(),
            cfg.session.display()
        );
    }
    let tmp;
    let dir = match &args.keep {
        Some(d) => {
            std::fs::create_dir_all(d).with_context(|| format!("--keep {}", d.display()))?;
            d.clone()
        }
        None => {
            tmp = tempfile::tempdir().context("cannot create a temporary directory")?;
            tmp.path().to_path_buf()
        }
    };
    beatforce_app::init_logging();
    let stop = beatforce_app::stop_on_signal()?;
    let mut rng = ChaCha8Rng::seed_from_u64(args.seed);
    let mut violations = Vec::new();
    let mut runs = Vec::new();
    let mut by_kind: BTreeMap<String, u64> = BTreeMap::new();
    for i in 0..args.runs {
        if stop.load(std::sync::atomic::Ordering::SeqCst) {
            break;
        }
        let kind = cfg.kinds[i as usize % cfg.kinds.len()].clone();
        let at_s = rng.random_range(cfg.window_s[0]..=cfg.window_s[1]);
        let r = if kind == "overload" {
            cfg.overload_ms
        } else {
            cfg.freeze_ms
        };
        let param_ms = rng.random_range(r[0]..=r[1]);
        let plan = Plan {
            kind,
            at_s,
            param_ms,
        };
        tracing::info!(run = i, kind = %plan.kind, at_s, param_ms, "injecting");
        let r = run_one(i, &plan, &cfg, &dir, &mut violations)?;
        if r["injected"].as_bool() == Some(true) {
            *by_kind.entry(plan.kind.clone()).or_default() += 1;
        }
        if !args.json {
            println!(
                "run {i:>4} {:<18} at {:5.2} s ({:6.1} ms): peak {:6.3} N, reaction {} ms, lost {}",
                plan.kind,
                plan.at_s,
                plan.param_ms,
                r["peak_force_n"].as_f64().unwrap_or(f64::NAN),
                r["reaction_ms"],
                r["samples_lost"]
            );
        }
        runs.push(r);
    }
    let max_of = |key: &str, only_controller: bool| {
        runs.iter()
            .filter(|r| {
                !only_controller
                    || (r["injected"].as_bool() == Some(true)
                        && target_binary(r["kind"].as_str().unwrap_or(""))
                            == Some("force-controller"))
            })
            .filter_map(|r| r[key].as_f64())
            .fold(None, |m: Option<f64>, x| Some(m.map_or(x, |m| m.max(x))))
    };
    let summary = json!({
        "runs": runs.len(),
        "seed": args.seed,
        "injected": by_kind.values().sum::<u64>(),
        "by_kind": by_kind,
        "violations": violations,
        "max_force_n": max_of("peak_force_n", false),
        "max_reaction_ms": max_of("reaction_ms", true),
        "max_reaction_ms_any_run": max_of("reaction_ms", false),
        "max_reaction_after_last_command_ms": max_of("hold_reaction_ms_max", true),
        "runs_disabled_before_fault": runs
            .iter()
            .filter(|r| r["disabled_before_fault"] == true)
            .count(),
        "samples_lost": runs.iter().filter_map(|r| r["samples_lost"].as_u64()).sum::<u64>(),
        "force_limit_n": cfg.force_limit_n,
        "per_run": runs,
    });
    if args.json {
        println!("{}", serde_json::to_string(&summary)?);
    } else {
        println!(
            "{} runs, {} faults injected, {} violations; max force {} N, max reaction (controller faults) {} ms, samples lost {}",
            summary["runs"],
            summary["injected"],
            violations.len(),
            summary["max_force_n"],
            summary["max_reaction_ms"],
            summary["samples_lost"]
        );
        for v in &violations {
            println!("VIOLATION {v}");
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_campaign_parses() {
        let text = include_str!("../../../config/faults.toml");
        let f = FaultsFile::parse(text, "faults.toml").unwrap();
        assert!(f.kinds.len() >= 10);
    }

    #[test]
    fn bad_campaigns_are_one_line_errors_naming_the_key() {
        let good = include_str!("../../../config/faults.toml");
        for (from, to, want) in [
            ("window_s = [", "window_s = [-1.0, ", "window_s"),
            ("kinds = [", "kinds = [\"explode\", ", "explode"),
            ("force_limit_n =", "force_limit_n = -1.0 #", "force_limit_n"),
        ] {
            let text = good.replacen(from, to, 1);
            let e = FaultsFile::parse(&text, "f.toml").unwrap_err().to_string();
            assert!(e.contains("f.toml") && e.contains(want), "{e}");
            assert!(!e.contains('\n'), "{e}");
        }
        let e = FaultsFile::parse(&format!("{good}\nextra = 1\n"), "f.toml").unwrap_err();
        assert!(e.to_string().contains("extra"), "{e}");
    }

    #[test]
    fn every_channel_has_its_publisher() {
        for ch in Channel::ALL {
            assert!(!publisher_of(ch.name()).is_empty(), "{}", ch.name());
        }
        assert_eq!(publisher_of("d2m2/servo_jf"), "force-controller");
        assert_eq!(publisher_of("heart/estimate"), "heart-estimator");
        assert_eq!(publisher_of("heart/measured_cp"), "d2m2-driver");
        assert_eq!(publisher_of("davinci/measured_cp"), "davinci-tracker");
    }

    #[test]
    fn hostile_samples_are_rejected_by_validation() {
        let b = beatforce_ipc::Bounds::default();
        for k in 0..3 {
            assert!(
                hostile_torque(k, 5, 1_000, 10).check_content(&b).is_err(),
                "{k}"
            );
        }
        for k in 0..4 {
            assert!(
                hostile_console(k, 1_000, 10).check_content(&b).is_err(),
                "{k}"
            );
        }
        for k in [0, 1, 2, 3, 5] {
            assert!(
                hostile_estimate(k, 1_000, 10).check_content(&b).is_err(),
                "{k}"
            );
        }
    }
}
