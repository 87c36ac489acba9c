//! `beatforce session`: a complete console session, one OS process per job,
//! supervised.
//!
//! Start order: recorder, force-controller, heart-estimator, davinci-tracker,
//! console, and the d2m2-driver last; each process is started only once the
//! one before has said `Running` on its heartbeat (every port of it exists),
//! so the driver's first tick reaches every subscriber and the recorder
//! misses nothing. The driver ends the session after its ticks; the others
//! follow (they see its publisher leave); the recorder is stopped last
//! (SIGINT) and finishes its file. Ctrl-C (or SIGTERM) of the session stops
//! the driver first and then the others the same way. Children run in their
//! own process group, so a terminal's Ctrl-C reaches only this supervisor,
//! which orders the shutdown.
//!
//! A process that dies during the session: one named in `[supervisor]
//! restart` (the heart estimator, the tracker, the scripted console) is
//! started again, up to `max_restarts` times, and rejoins on the driver's
//! next tick without a restart of the others (the estimator re-converges;
//! meanwhile the controller has lost the heart motion and retracts). A dead
//! force controller or recorder does not stop the session either: the driver holds,
//! then disables the robot (see d2m2-driver), and runs its clock to the end;
//! the recorder's file stays `.partial`. No death ends the session: every
//! input's loss has its defined reaction in the controller (console lost:
//! Hold; heart motion lost: Retract) and only the driver's end ends it.
//! Whenever processes ran, the summary is printed (JSON: `failed`, `error`,
//! per process `exit_code`, `killed_by_signal`, `restarted`); the exit
//! status is 0 if every process (or its restarted instance) ended cleanly,
//! 1 if the session ran but a process failed, 2 if it could not start.
//!
//! Afterwards the session prefix's iceoryx2 files are removed (iceoryx2
//! keeps one segment per prefix by design) and checked to be gone.
//!
//! `--console keyboard` runs the interactive console (`console --input
//! keyboard`) in this terminal: the console child inherits stdin, stdout
//! and stderr and stays in the supervisor's (foreground) process group, so
//! it may read the terminal and set raw mode (a child in a background
//! group would be stopped by SIGTTIN/SIGTTOU; in raw mode Ctrl-C is a key
//! the console takes as quit). While it runs, nothing else writes to the
//! terminal: the supervisor's own stderr and every other child's stderr go
//! to `<tmp>/beatforce-<prefix>/session.log` (the original stderr is
//! restored afterwards, and the path is printed if anything failed). Every
//! child but the console still reports on a stdout pipe; the console
//! writes its ProcessReport line to `--report <tmp>/beatforce-<prefix>/console-report.json`,
//! which the supervisor reads when the console exits. The surgeon's `q`
//! ends the console and with it the session (stopped like Ctrl-C).
//! `--console script` (the default) is unchanged.

use anyhow::{Context, Result, bail};
use beatforce_app::{ProcessReport, check_range, parse_toml, read_toml};
use beatforce_ipc::{
    Channel, Heartbeat, ProcessKind, ProcessState, Subscriber, SubscriberOptions, WaitOutcome,
};
use serde::Deserialize;
use serde_json::{Value, json};
use std::collections::BTreeMap;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// The nice value of every process but the driver and the controller.
const FOLLOWER_NICE: libc::c_int = 10;

#[derive(clap::Args)]
pub struct Args {
    /// Session settings (TOML).
    #[arg(long, default_value = "config/session.toml", value_name = "PATH")]
    pub config: PathBuf,
    /// Duration, s (overrides the file's): simulated time, which is
    /// wall-clock time unless --lockstep.
    #[arg(long, value_name = "S")]
    pub duration: Option<f64>,
    /// The MCAP recording (overrides the file's `out`).
    #[arg(long, value_name = "FILE.mcap")]
    pub out: Option<PathBuf>,
    /// The heart-motion recording (MCAP or `t,x,y,z` CSV; overrides the
    /// file's `heart`), e.g. an in vivo track.
    #[arg(long, value_name = "FILE")]
    pub heart: Option<String>,
    /// Lockstep: the driver advances simulated time only when the command
    /// of each tick has arrived (reproduces `beatforce simulate`).
    #[arg(long)]
    pub lockstep: bool,
    /// iceoryx2 prefix of this session (a-z, 0-9, _; default `s<pid>`, so
    /// sessions side by side never collide).
    #[arg(long)]
    pub prefix: Option<String>,
    /// Print exactly one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
    /// Restart no process that dies (overrides the file's
    /// `[supervisor] restart`).
    #[arg(long)]
    pub no_restart: bool,
    /// The console: `script` (the session file's `console_script`,
    /// unattended) or `keyboard` (interactive, in this terminal).
    #[arg(long, default_value = "script", value_name = "script|keyboard")]
    pub console: String,
}

/// `config/session.toml`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct SessionFile {
    scenario: String,
    heart: String,
    duration_s: f64,
    out: PathBuf,
    controller: String,
    heart_input: String,
    console_script: String,
    tracking: TrackingFile,
    supervisor: SupervisorFile,
    /// Each process's own settings file, by binary name, passed to it as
    /// `--config` (paths relative to the working directory). A process
    /// without an entry runs on its built-in defaults, which equal its
    /// shipped `config/<binary>.toml`.
    #[serde(default)]
    configs: BTreeMap<String, PathBuf>,
}

/// The session's processes, by binary name.
const PROCESSES: [&str; 6] = [
    "recorder",
    "force-controller",
    "heart-estimator",
    "davinci-tracker",
    "console",
    "d2m2-driver",
];

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct TrackingFile {
    estimator: String,
    rate_hz: f64,
    latency_ms: f64,
    dropout: f64,
    blend_s: f64,
    noise_mm: Option<f64>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct SupervisorFile {
    startup_timeout_s: f64,
    shutdown_timeout_s: f64,
    /// Processes restarted when they die during the session (by binary
    /// name); default none.
    #[serde(default)]
    restart: Vec<String>,
    /// Restarts per process, at most; default 3.
    #[serde(default = "default_max_restarts")]
    max_restarts: u32,
}

fn default_max_restarts() -> u32 {
    3
}

/// The processes the supervisor may restart: the ones the others survive
/// without (the driver holds and disables without a controller, so
/// restarting the controller could not bring the robot back; a new
/// recorder would need a new file).
const RESTARTABLE: [&str; 3] = ["heart-estimator", "davinci-tracker", "console"];

impl SessionFile {
    fn parse(text: &str, file: &str) -> Result<Self> {
        let s: Self = parse_toml(text, file)?;
        check_range(file, "duration_s", s.duration_s, 0.0, 3600.0)?;
        check_range(
            file,
            "supervisor.startup_timeout_s",
            s.supervisor.startup_timeout_s,
            0.0,
            600.0,
        )?;
        check_range(
            file,
            "supervisor.shutdown_timeout_s",
            s.supervisor.shutdown_timeout_s,
            0.0,
            600.0,
        )?;
        for name in &s.supervisor.restart {
            if !RESTARTABLE.contains(&name.as_str()) {
                bail!(
                    "{file}: supervisor.restart: {name:?}: allowed {}",
                    RESTARTABLE.join(", ")
                );
            }
        }
        if s.supervisor.max_restarts > 100 {
            bail!(
                "{file}: supervisor.max_restarts = {} is out of range [0, 100]",
                s.supervisor.max_restarts
            );
        }
        for name in s.configs.keys() {
            if !PROCESSES.contains(&name.as_str()) {
                bail!(
                    "{file}: configs.{name}: not a session process; allowed {}",
                    PROCESSES.join(", ")
                );
            }
        }
        if !["estimate", "truth", "none"].contains(&s.heart_input.as_str()) {
            bail!(
                "{file}: heart_input = {:?}: allowed estimate, truth, none",
                s.heart_input
            );
        }
        if beatforce_control::LawKind::from_name(&s.controller).is_none() {
            bail!(
                "{file}: controller = {:?}: allowed kb-dob, paper, paper-eq11, elastic, pi",
                s.controller
            );
        }
        Ok(s)
    }

    fn load(path: &Path) -> Result<Self> {
        read_toml(path, Self::parse)
    }
}

/// One child process of the session.
struct Proc {
    name: &'static str,
    kind: ProcessKind,
    child: Option<Child>,
    pid: u32,
    status: Option<ExitStatus>,
    report: Option<ProcessReport>,
    /// Where its ProcessReport is written instead of stdout (the keyboard
    /// console).
    report_file: Option<PathBuf>,
    /// Set when the supervisor had to SIGKILL it.
    killed: bool,
    /// It died and a new instance replaced it.
    replaced: bool,
    /// CPU time used (user + system), s: read from /proc just before each
    /// reaping attempt, so the last reading is the exited process's total.
    cpu_s: Option<f64>,
    /// Its death (without a restart) was logged.
    reported_death: bool,
}

impl Proc {
    /// Reaps the child if it has exited; true when it has.
    fn poll(&mut self) -> Result<bool> {
        if self.status.is_some() {
            return Ok(true);
        }
        let Some(child) = self.child.as_mut() else {
            return Ok(true);
        };
        self.cpu_s = cpu_seconds(self.pid).or(self.cpu_s);
        match child
            .try_wait()
            .with_context(|| format!("wait for {}", self.name))?
        {
            Some(status) => {
                self.status = Some(status);
                let mut out = String::new();
                if let Some(mut stdout) = child.stdout.take() {
                    let _ = stdout.read_to_string(&mut out);
                }
                if let Some(path) = &self.report_file {
                    out = std::fs::read_to_string(path).unwrap_or_default();
                }
                self.report = out
                    .lines()
                    .rev()
                    .find_map(|l| serde_json::from_str::<ProcessReport>(l).ok());
                Ok(true)
            }
            None => Ok(false),
        }
    }

    fn signal(&self, sig: libc::c_int) {
        if self.status.is_none() {
            // SAFETY: kill(2) on a pid we spawned and have not reaped yet
            // (so it cannot have been reused); no memory is involved.
            unsafe {
                libc::kill(self.pid as libc::pid_t, sig);
            }
        }
    }

    /// Waits up to `timeout` for it to exit; SIGKILLs it after that.
    fn wait_or_kill(&mut self, timeout: Duration) -> Result<()> {
        let end = Instant::now() + timeout;
        while !self.poll()? {
            if Instant::now() >= end {
                tracing::warn!(process = self.name, "did not exit in time: killing it");
                self.signal(libc::SIGKILL);
                self.killed = true;
                if let Some(c) = self.child.as_mut() {
                    let _ = c.wait();
                }
                let _ = self.poll();
                break;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        Ok(())
    }

    fn failed(&self) -> bool {
        self.killed || self.status.is_some_and(|s| !s.success())
    }
}

fn binary(name: &str) -> Result<PathBuf> {
    let me = std::env::current_exe().context("cannot locate the beatforce executable")?;
    let path = me.with_file_name(name);
    if !path.is_file() {
        bail!(
            "{}: not found next to beatforce (build the workspace: cargo build --release --workspace)",
            path.display()
        );
    }
    Ok(path)
}

pub fn run(args: Args) -> Result<()> {
    let mut cfg = SessionFile::load(&args.config)?;
    if args.no_restart {
        cfg.supervisor.restart.clear();
    }
    if let Some(d) = args.duration {
        if !(d.is_finite() && d > 0.0 && d <= 3600.0) {
            bail!("--duration {d}: out of range (0, 3600]");
        }
        cfg.duration_s = d;
    }
    if let Some(heart) = &args.heart {
        beatforce_heart::HeartSource::load(heart, 0).with_context(|| format!("--heart {heart}"))?;
        cfg.heart = heart.clone();
    }
    let out = args.out.clone().unwrap_or_else(|| cfg.out.clone());
    let prefix = args
        .prefix
        .clone()
        .unwrap_or_else(|| format!("s{}", std::process::id()));
    beatforce_ipc::validate_prefix(&prefix).with_context(|| format!("--prefix {prefix}"))?;
    // The scenario must load here, with the processes' own loader, so a bad
    // name fails before anything starts.
    beatforce_sim::Scenario::load(&cfg.scenario)
        .with_context(|| format!("{}: scenario", args.config.display()))?;
    if let Some(parent) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("--out {}: cannot create its directory", out.display()))?;
    }
    if !beatforce_ipc::session_files(&prefix, None).is_empty() {
        bail!("--prefix {prefix}: a session with this prefix exists (or left files behind)");
    }
    let keyboard = match args.console.as_str() {
        "script" => None,
        "keyboard" => {
            if !std::io::IsTerminal::is_terminal(&std::io::stdout()) {
                bail!("--console keyboard: stdout is not a terminal");
            }
            let dir = std::env::temp_dir().join(format!("beatforce-{prefix}"));
            std::fs::create_dir_all(&dir)
                .with_context(|| format!("cannot create {}", dir.display()))?;
            let report = dir.join("console-report.json");
            let _ = std::fs::remove_file(&report);
            Some(KeyboardConsole {
                log: dir.join("session.log"),
                report,
            })
        }
        other => bail!("--console {other}: allowed script, keyboard"),
    };
    beatforce_app::init_logging();
    let stop = beatforce_app::stop_on_signal()?;

    let duration = format!("{}", cfg.duration_s);
    let mut common: Vec<String> = [
        "--scenario",
        &cfg.scenario,
        "--prefix",
        &prefix,
        "--duration",
        &duration,
        "--heart",
        &cfg.heart,
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    if args.lockstep {
        common.push("--lockstep".into());
    }
    let t = &cfg.tracking;
    let mut tracking: Vec<String> = vec![
        "--estimator".into(),
        t.estimator.clone(),
        "--rate-hz".into(),
        t.rate_hz.to_string(),
        "--latency-ms".into(),
        t.latency_ms.to_string(),
        "--dropout".into(),
        t.dropout.to_string(),
        "--blend-s".into(),
        t.blend_s.to_string(),
    ];
    if let Some(n) = t.noise_mm {
        tracking.extend(["--noise-mm".into(), n.to_string()]);
    }
    let with = |extra: &[&str]| -> Vec<String> {
        let mut v = common.clone();
        v.extend(extra.iter().map(|s| s.to_string()));
        v
    };
    let out_s = out.display().to_string();
    // The processes that take the tracking flags too.
    let with_tracking = |extra: &[&str]| -> Vec<String> {
        let mut v = with(extra);
        v.extend(tracking.iter().cloned());
        v
    };
    let recorder_args = with_tracking(&[
        "--controller",
        &cfg.controller,
        "--heart-input",
        &cfg.heart_input,
        "--desired-force",
        "console",
        "--out",
        &out_s,
    ]);
    let plan: Vec<(&'static str, ProcessKind, Vec<String>)> = vec![
        ("recorder", ProcessKind::Recorder, recorder_args),
        (
            "force-controller",
            ProcessKind::ForceController,
            with(&[
                "--controller",
                &cfg.controller,
                "--heart-input",
                &cfg.heart_input,
                "--desired-force",
                "console",
                "--blend-s",
                &t.blend_s.to_string(),
            ]),
        ),
        (
            "heart-estimator",
            ProcessKind::HeartEstimator,
            with_tracking(&[]),
        ),
        (
            "davinci-tracker",
            ProcessKind::DavinciTracker,
            with_tracking(&[]),
        ),
        (
            "console",
            ProcessKind::Console,
            match &keyboard {
                None => with(&["--script", &cfg.console_script]),
                Some(k) => with(&[
                    "--input",
                    "keyboard",
                    "--recording",
                    &out_s,
                    "--report",
                    &k.report.display().to_string(),
                ]),
            },
        ),
        ("d2m2-driver", ProcessKind::D2m2Driver, with(&[])),
    ];
    let mut plan = plan;
    for (name, _, argv) in &mut plan {
        if let Some(path) = cfg.configs.get(*name) {
            if !path.is_file() {
                bail!(
                    "{}: configs.{name} = {:?}: no such file",
                    args.config.display(),
                    path.display()
                );
            }
            argv.extend(["--config".to_owned(), path.display().to_string()]);
        }
    }
    let binaries = plan
        .iter()
        .map(|(name, _, _)| binary(name))
        .collect::<Result<Vec<_>>>()?;

    let started = Instant::now();
    let mut procs: Vec<Proc> = Vec::new();
    let quiet = match &keyboard {
        Some(k) => Some(QuietStderr::to(&k.log)?),
        None => None,
    };
    let outcome = supervise(
        &args,
        &cfg,
        &prefix,
        &plan,
        &binaries,
        &stop,
        &mut procs,
        keyboard.as_ref().zip(quiet.as_ref()),
    );
    // Whatever happened: stop every process still running, in order.
    let down = shutdown(&mut procs, &cfg);
    drop(quiet); // the terminal's stderr again
    if let Some(k) = &keyboard {
        let _ = std::fs::remove_file(&k.report);
        if outcome.is_err() || down.is_err() || procs.iter().any(Proc::failed) {
            eprintln!("session log: {}", k.log.display());
        }
    }
    down?;
    let wall_s = started.elapsed().as_secs_f64();
    let failures = beatforce_ipc::remove_session_files(&prefix, None);
    let leftovers = beatforce_ipc::session_files(&prefix, None);
    let outcome = match outcome {
        Err(e) if procs.is_empty() => return Err(e), // nothing ran: one line
        other => other,
    };

    // Failed: exited with an error or killed, and not replaced by a
    // restarted instance.
    let failed: Vec<&str> = procs
        .iter()
        .filter(|p| p.failed() && !p.replaced)
        .map(|p| p.name)
        .collect();
    let summary = summarize(
        &procs,
        &out,
        &prefix,
        args.lockstep,
        stop.load(Ordering::SeqCst),
    );
    let error = outcome.as_ref().err().map(beatforce_app::one_line);
    let summary = match summary {
        Value::Object(mut m) => {
            m.insert("wall_s".into(), json!(wall_s));
            m.insert("iceoryx2_leftovers".into(), json!(leftovers.len()));
            m.insert("failed".into(), json!(failed));
            m.insert("error".into(), json!(error));
            Value::Object(m)
        }
        v => v,
    };
    if !failures.is_empty() {
        tracing::warn!(?failures, "could not remove some session files");
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        print_text(&summary);
    }
    // The session ran: its summary is out; a failure is exit status 1.
    if let Some(e) = error {
        return Err(beatforce_app::Failed::new(1, format!("session failed: {e}")).into());
    }
    if !failed.is_empty() {
        return Err(beatforce_app::Failed::new(
            1,
            format!("session failed: {} exited with an error", failed.join(", ")),
        )
        .into());
    }
    Ok(())
}

/// `--console keyboard`: where the logs and the console's report go.
struct KeyboardConsole {
    log: PathBuf,
    report: PathBuf,
}

/// While alive, this process's stderr (fd 2) is a log file; dropping it
/// restores the original stderr, which it keeps for the console.
struct QuietStderr {
    original: std::os::fd::OwnedFd,
    log: std::fs::File,
}

impl QuietStderr {
    fn to(path: &Path) -> Result<Self> {
        use std::os::fd::{AsRawFd, FromRawFd};
        let log = std::fs::File::create(path)
            .with_context(|| format!("cannot create {}", path.display()))?;
        // SAFETY: dup(2) of our own stderr; the new descriptor is owned here.
        let fd = unsafe { libc::dup(2) };
        if fd < 0 {
            bail!("dup(stderr): {}", std::io::Error::last_os_error());
        }
        // SAFETY: `fd` is a fresh descriptor nobody else owns.
        let original = unsafe { std::os::fd::OwnedFd::from_raw_fd(fd) };
        // SAFETY: dup2(2) onto fd 2 with a descriptor we own.
        if unsafe { libc::dup2(log.as_raw_fd(), 2) } < 0 {
            bail!("dup2(log, stderr): {}", std::io::Error::last_os_error());
        }
        Ok(Self { original, log })
    }
}

impl Drop for QuietStderr {
    fn drop(&mut self) {
        use std::os::fd::AsRawFd;
        // SAFETY: dup2(2) of a descriptor we own back onto fd 2.
        unsafe {
            libc::dup2(self.original.as_raw_fd(), 2);
        }
    }
}

/// Starts the processes in order and waits for the session to end.
#[allow(clippy::too_many_arguments)]
fn supervise(
    args: &Args,
    cfg: &SessionFile,
    prefix: &str,
    plan: &[(&'static str, ProcessKind, Vec<String>)],
    binaries: &[PathBuf],
    stop: &AtomicBool,
    procs: &mut Vec<Proc>,
    keyboard: Option<(&KeyboardConsole, &QuietStderr)>,
) -> Result<()> {
    let session = beatforce_app::open_session(prefix, "supervisor", args.lockstep)?;
    let startup = Duration::from_secs_f64(cfg.supervisor.startup_timeout_s);
    let mut restarts_done: Vec<&'static str> = Vec::new();
    for ((name, kind, flags), bin) in plan.iter().zip(binaries) {
        if stop.load(Ordering::SeqCst) {
            return Ok(());
        }
        let mut beats: Subscriber<Heartbeat> = session.subscriber(
            Channel::Heartbeat(*kind),
            SubscriberOptions::new().buffer_size(16),
        )?;
        procs.push(spawn(name, *kind, flags, bin, keyboard)?);
        let p = procs.last_mut().expect("just pushed");
        if *kind == ProcessKind::D2m2Driver {
            break; // the driver starts the ticks; nothing waits on it
        }
        wait_running(p, &mut beats, startup, stop)?;
    }
    // The session runs until the driver ends (or a signal, or a failure).
    loop {
        if stop.load(Ordering::SeqCst) {
            tracing::info!("interrupted: stopping the session");
            return Ok(());
        }
        let mut restart = Vec::new();
        for (i, p) in procs.iter_mut().enumerate() {
            if p.replaced || !p.poll()? || p.kind == ProcessKind::D2m2Driver || !p.failed() {
                continue;
            }
            if !p.reported_death {
                // Its iceoryx2 resources: a dead subscriber would block
                // lossless (lockstep) publishers, a dead publisher keeps its
                // channel's one publisher slot.
                if let Err(e) = session.cleanup_dead_nodes() {
                    tracing::warn!(process = p.name, "cleaning its dead node failed: {e}");
                }
            }
            let restarts = restarts_done.iter().filter(|n| **n == p.name).count() as u32;
            if cfg.supervisor.restart.iter().any(|r| r == p.name)
                && restarts < cfg.supervisor.max_restarts
                && !(keyboard.is_some() && p.kind == ProcessKind::Console)
            {
                restart.push(i);
            } else if !p.reported_death {
                p.reported_death = true;
                tracing::warn!(process = p.name, status = ?p.status, "died (not restarted)");
            }
        }
        for i in restart {
            let (name, kind) = (procs[i].name, procs[i].kind);
            let (_, _, flags) = plan
                .iter()
                .find(|(n, _, _)| *n == name)
                .context("restart: not in the plan")?;
            let bin = &binaries[plan.iter().position(|(n, _, _)| *n == name).unwrap_or(0)];
            tracing::warn!(process = name, status = ?procs[i].status, "died: restarting it");
            procs[i].replaced = true;
            restarts_done.push(name);
            procs.push(spawn(name, kind, flags, bin, keyboard)?);
        }
        for p in procs.iter_mut().filter(|p| !p.replaced) {
            if keyboard.is_some() && p.kind == ProcessKind::Console && p.poll()? {
                // The surgeon quit: the session ends.
                tracing::info!("the keyboard console quit: stopping the session");
                return Ok(());
            }
        }
        let driver = procs
            .iter_mut()
            .find(|p| p.kind == ProcessKind::D2m2Driver)
            .context("no driver")?;
        if driver.poll()? {
            if driver.failed() {
                bail!(
                    "d2m2-driver (pid {}) failed: {:?}",
                    driver.pid,
                    driver.status
                );
            }
            return Ok(());
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Starts one process of the plan (in its own process group; every process
/// but the driver and the controller at nice 10).
fn spawn(
    name: &'static str,
    kind: ProcessKind,
    flags: &[String],
    bin: &Path,
    keyboard: Option<(&KeyboardConsole, &QuietStderr)>,
) -> Result<Proc> {
    let kind = &kind;
    let mut cmd = Command::new(bin);
    cmd.args(flags);
    let interactive = *kind == ProcessKind::Console && keyboard.is_some();
    match keyboard {
        Some((_, quiet)) if interactive => {
            // The terminal, and the foreground process group.
            cmd.stdin(Stdio::inherit())
                .stdout(Stdio::inherit())
                .stderr(Stdio::from(quiet.original.try_clone()?));
        }
        Some((_, quiet)) => {
            cmd.stdin(Stdio::null())
                .stdout(Stdio::piped())
                .stderr(Stdio::from(quiet.log.try_clone()?));
            std::os::unix::process::CommandExt::process_group(&mut cmd, 0);
        }
        None => {
            cmd.stdin(Stdio::null())
                .stdout(Stdio::piped())
                .stderr(Stdio::inherit());
            std::os::unix::process::CommandExt::process_group(&mut cmd, 0);
        }
    }
    if std::env::var_os("RUST_LOG").is_none() {
        cmd.env("RUST_LOG", "warn");
    }
    let child = cmd
        .spawn()
        .with_context(|| format!("cannot start {}", bin.display()))?;
    let pid = child.id();
    if !matches!(kind, ProcessKind::D2m2Driver | ProcessKind::ForceController) {
        // The servo loop (driver ⇄ controller) comes first on the two
        // cores: everything else runs at a lower priority (nice 10, no
        // real-time scheduling). Best effort: a refusal only logs.
        // SAFETY: setpriority(2) on a pid we just spawned; no memory.
        let r = unsafe { libc::setpriority(libc::PRIO_PROCESS, pid as libc::id_t, FOLLOWER_NICE) };
        if r != 0 {
            tracing::debug!(process = name, "setpriority refused");
        }
    }
    tracing::info!(process = name, pid, "started");
    Ok(Proc {
        name,
        kind: *kind,
        child: Some(child),
        pid,
        status: None,
        report: None,
        report_file: keyboard
            .filter(|_| interactive)
            .map(|(k, _)| k.report.clone()),
        killed: false,
        replaced: false,
        cpu_s: None,
        reported_death: false,
    })
}

/// The CPU time (user + system) process `pid` has used, s, from
/// `/proc/<pid>/stat` (an exited, not yet reaped child still has its
/// totals there); `None` once it is gone.
fn cpu_seconds(pid: u32) -> Option<f64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // The fields after the command name (which may hold spaces): state is
    // field 3, utime 14, stime 15 (clock ticks).
    let mut fields = stat.get(stat.rfind(')')? + 2..)?.split_whitespace();
    let utime: f64 = fields.nth(11)?.parse().ok()?;
    let stime: f64 = fields.next()?.parse().ok()?;
    // SAFETY: sysconf(3) reads a system constant; no memory is involved.
    let ticks_per_s = unsafe { libc::sysconf(libc::_SC_CLK_TCK) };
    (ticks_per_s > 0).then(|| (utime + stime) / ticks_per_s as f64)
}

/// Waits for `p`'s `Running` heartbeat.
fn wait_running(
    p: &mut Proc,
    beats: &mut Subscriber<Heartbeat>,
    timeout: Duration,
    stop: &AtomicBool,
) -> Result<()> {
    let end = Instant::now() + timeout;
    loop {
        while let Some(hb) = beats.try_receive(beatforce_ipc::monotonic_now_ns())? {
            if hb.pid == p.pid && hb.state() == Some(ProcessState::Running) {
                tracing::info!(process = p.name, "running");
                return Ok(());
            }
        }
        if p.poll()? {
            bail!("{} exited during start-up ({:?})", p.name, p.status);
        }
        if stop.load(Ordering::SeqCst) {
            return Ok(());
        }
        let now = Instant::now();
        if now >= end {
            bail!("{} did not start within {:?}", p.name, timeout);
        }
        let _: WaitOutcome = beats.wait_until(end.min(now + Duration::from_millis(50)))?;
    }
}

/// Stops every process still running: the driver first, then the others in
/// reverse start order, the recorder last.
fn shutdown(procs: &mut [Proc], cfg: &SessionFile) -> Result<()> {
    let timeout = Duration::from_secs_f64(cfg.supervisor.shutdown_timeout_s);
    let order: Vec<usize> = {
        let mut v: Vec<usize> = (0..procs.len()).rev().collect();
        // Reverse start order puts the driver first and the recorder last.
        v.dedup();
        v
    };
    for &i in &order {
        let p = &mut procs[i];
        if p.kind == ProcessKind::Recorder {
            // Only once every publisher is gone: it must see their last samples.
            continue;
        }
        if !p.poll()? {
            // Followers end by themselves once the driver has left; give
            // them a moment before asking.
            let end = Instant::now() + Duration::from_millis(500);
            while !p.poll()? && Instant::now() < end {
                std::thread::sleep(Duration::from_millis(10));
            }
            p.signal(libc::SIGINT);
        }
        p.wait_or_kill(timeout)?;
    }
    if let Some(rec) = procs.iter_mut().find(|p| p.kind == ProcessKind::Recorder) {
        rec.signal(libc::SIGINT);
        rec.wait_or_kill(timeout)?;
    }
    Ok(())
}

fn summarize(procs: &[Proc], out: &Path, prefix: &str, lockstep: bool, interrupted: bool) -> Value {
    let processes: Vec<Value> = procs
        .iter()
        .map(|p| {
            json!({
                "name": p.name,
                "pid": p.pid,
                "exit_code": p.status.and_then(|s| s.code()),
                "interrupted": p.report.as_ref().map(|r| r.interrupted),
                "killed_by_signal": p.status.and_then(|s| std::os::unix::process::ExitStatusExt::signal(&s)),
                "restarted": p.replaced,
                "cpu_s": p.cpu_s,
            })
        })
        .collect();
    let report = |kind: ProcessKind| {
        procs
            .iter()
            .find(|p| p.kind == kind)
            .and_then(|p| p.report.as_ref())
    };
    let driver = report(ProcessKind::D2m2Driver)
        .map(|r| r.details.clone())
        .unwrap_or(Value::Null);
    let recorder = report(ProcessKind::Recorder);
    let mut channels = BTreeMap::new();
    for ch in Channel::ALL {
        let name = ch.name();
        let published: u64 = procs
            .iter()
            .filter_map(|p| p.report.as_ref())
            .filter_map(|r| r.published.get(name))
            .sum();
        let recorded = recorder
            .and_then(|r| r.received.get(name))
            .map(|c| c.accepted);
        channels.insert(
            name.to_owned(),
            json!({ "published": published, "recorded": recorded }),
        );
    }
    let complete = channels.values().all(|c| {
        c["recorded"].as_u64().is_some() && c["published"].as_u64() == c["recorded"].as_u64()
    });
    let pick = |k: &str| driver.get(k).cloned().unwrap_or(Value::Null);
    json!({
        "prefix": prefix,
        "mode": if lockstep { "lockstep" } else { "real-time" },
        "interrupted": interrupted,
        "processes": processes,
        "control": {
            "steps": pick("steps"),
            "period_us_p50": pick("period_us_p50"),
            "period_us_p99": pick("period_us_p99"),
            "period_us_max": pick("period_us_max"),
            "deadline_misses": pick("deadline_misses"),
            "held_steps": pick("held_steps"),
            "slips": pick("slips"),
            "slipped_s": pick("slipped_s"),
            "disabled_at_step": pick("disabled_at_step"),
            "hold_episodes": pick("hold_episodes"),
            "hold_reaction_ms_max": pick("hold_reaction_ms_max"),
            "hold_onsets_ns": pick("hold_onsets_ns"),
            "disabled_at_ns": pick("disabled_at_ns"),
        },
        "latency_us": pick("latency_us"),
        "force": {
            "scenario": pick("scenario"),
            "heart": pick("heart"),
            "axes": pick("axes"),
            "peak_force_n": pick("peak_force_n"),
            "stopped": pick("stopped"),
        },
        "contact": pick("contact"),
        "recording": {
            "path": out.display().to_string(),
            "complete": complete,
            "channels": channels,
        },
    })
}

fn print_text(s: &Value) {
    println!(
        "session {} ({}) · {} processes",
        s["prefix"].as_str().unwrap_or(""),
        s["mode"].as_str().unwrap_or(""),
        s["processes"].as_array().map_or(0, Vec::len)
    );
    for p in s["processes"].as_array().into_iter().flatten() {
        println!(
            "  {:<17} pid {}",
            p["name"].as_str().unwrap_or(""),
            p["pid"]
        );
    }
    let c = &s["control"];
    println!(
        "control: {} steps · period p50 {} µs, p99 {} µs, max {} µs · deadline misses {}",
        c["steps"],
        c["period_us_p50"],
        c["period_us_p99"],
        c["period_us_max"],
        c["deadline_misses"]
    );
    let l = &s["latency_us"];
    println!(
        "latency (force sample → torque command): p50 {} µs, p99 {} µs, max {} µs",
        l["p50"], l["p99"], l["max"]
    );
    println!(
        "{:<5} {:>15} {:>18} {:>15} {:>15}",
        "axis", "phase2 rms (N)", "phase2 max|e| (N)", "phase3 rms (N)", "peak force (N)"
    );
    for axis in ["x", "y", "z"] {
        let a = &s["force"]["axes"][axis];
        let f = |k: &str| a[k].as_f64().unwrap_or(f64::NAN);
        println!(
            "{:<5} {:>15.4} {:>18.4} {:>15.4} {:>15.3}",
            axis,
            f("phase2_rms_n"),
            f("phase2_max_abs_n"),
            f("phase3_rms_n"),
            f("peak_force_n")
        );
    }
    let t = &s["contact"];
    if t.is_object() {
        let f = |k: &str| t[k].as_f64().unwrap_or(f64::NAN);
        println!(
            "contact task: normal force rms {:.4} N · tangential tracking rms {:.3} mm · peak force {:.3} N · peak rate {:.1} N/s",
            f("normal_force_rms_n"),
            f("tangential_tracking_rms_mm"),
            f("peak_force_n"),
            f("peak_force_rate_n_s")
        );
    }
    let r = &s["recording"];
    println!(
        "recording: {} ({})",
        r["path"].as_str().unwrap_or(""),
        if r["complete"].as_bool() == Some(true) {
            "every published sample recorded"
        } else {
            "INCOMPLETE"
        }
    );
    for (name, c) in r["channels"].as_object().into_iter().flatten() {
        println!(
            "  {:<28} published {:>7} recorded {:>7}",
            name, c["published"], c["recorded"]
        );
    }
    println!("open it in Foxglove (File > Open local file) to plot every channel");
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_session_file_parses() {
        let cfg = SessionFile::parse(
            include_str!("../../../config/session.toml"),
            "config/session.toml",
        )
        .unwrap();
        assert_eq!(cfg.scenario, "paper-fig7");
        assert_eq!(cfg.duration_s, 20.0);
        // Every process gets its shipped settings file.
        let named: Vec<&str> = cfg.configs.keys().map(String::as_str).collect();
        let mut all = PROCESSES.to_vec();
        all.sort_unstable();
        assert_eq!(named, all);
        for (name, path) in &cfg.configs {
            assert_eq!(path, &PathBuf::from(format!("config/{name}.toml")));
        }
    }

    #[test]
    fn bad_session_files_are_one_line_errors_naming_the_key() {
        let good = include_str!("../../../config/session.toml");
        for (from, to, needle) in [
            (
                "duration_s = 20.0",
                "duration_s = -1.0",
                "duration_s = -1 is out of range",
            ),
            (
                "heart_input = \"estimate\"",
                "heart_input = \"x\"",
                "heart_input",
            ),
            (
                "controller = \"kb-dob\"",
                "controller = \"pid\"",
                "controller",
            ),
            (
                "[supervisor]",
                "[supervisor]\nbogus = 1",
                "unknown field `bogus`",
            ),
            (
                "d2m2-driver = \"config/d2m2-driver.toml\"",
                "d2m2-drivr = \"config/d2m2-driver.toml\"",
                "configs.d2m2-drivr: not a session process",
            ),
        ] {
            let text = good.replacen(from, to, 1);
            assert_ne!(text, good, "{from}");
            let e = SessionFile::parse(&text, "s.toml").unwrap_err().to_string();
            assert!(e.contains(needle) && e.starts_with("s.toml: "), "{e}");
            assert!(!e.contains('\n'), "{e}");
        }
    }
}

#[cfg(test)]
#[path = "session_cmd_hostile.rs"]
mod hostile;
