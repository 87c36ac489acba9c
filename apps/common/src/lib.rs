//! # beatforce-app: the shell every beatforce process shares
//!
//! Process conventions, written once: a bad flag or any failure is one line
//! on stderr and exit status 2 (help and version exit 0); logs go to stderr
//! through `tracing` (`RUST_LOG` filters, default `info`); the processes
//! read their settings files alike ([`parse_toml`], [`check_range`],
//! [`load_toml`]) and their timeouts from one TOML shape; the session flags
//! ([`SessionArgs`]) and the tracking flags ([`TrackingArgs`]) are the same
//! everywhere; the processes that follow the driver's servo tick do so with
//! one [`TickFollower`] (another per-tick message: [`StepFollower`]; the
//! loop around it: [`follow`]); every process beats ([`Beat`]) and ends by printing
//! one JSON line ([`ProcessReport`]) that `beatforce session` collects; its
//! `main` is one call of [`main`].
//!
//! ```
//! use beatforce_app::Timeouts;
//! let t = Timeouts::from_toml("startup_timeout_s = 1.0\ntick_timeout_s = 0.5\n", "x.toml").unwrap();
//! assert_eq!(t.tick_timeout_s, 0.5);
//! assert!(Timeouts::from_toml("tick_timeout = 1.0", "x.toml").is_err());
//! ```

mod config;
mod control_loop;
mod follow;
mod report;
mod tracking;

pub use config::{check_range, check_range_closed, load_toml, parse_toml, read_toml};
pub use control_loop::{
    ControlLoop, DesiredForce, HeartFeed, TickInputs, TickOutput, machine_mode, wire_mode,
};
pub use follow::{
    Beat, Followed, StepFollower, Stepped, Tick, TickFollower, follow, open_session,
    science_time_s, wire_time_ns,
};
pub use report::{ChannelCounts, ProcessReport, contact_json};
pub use tracking::TrackingArgs;

use anyhow::{Context, Result};
use beatforce_sim::Scenario;
use serde::Deserialize;
use std::path::Path;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// Parses the command line; on `--help`/`--version` or a usage error, prints
/// clap's text and returns the exit code to leave with (0 or 2).
pub fn parse_args<P: clap::Parser>() -> Result<P, ExitCode> {
    P::try_parse().map_err(|e| {
        let _ = e.print();
        if e.use_stderr() {
            ExitCode::from(2)
        } else {
            ExitCode::SUCCESS
        }
    })
}

/// The exit code of `result`, printing an error as one line
/// (`<program>: error: <cause: cause: …>`).
pub fn finish(program: &str, result: Result<()>) -> ExitCode {
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // One write(2) of the whole line: processes of a session share
            // one stderr, and a line written in pieces interleaves with the
            // others' (a pipe write of at most 4096 bytes is atomic).
            let line = format!("{program}: error: {}\n", one_line(&e));
            let _ = std::io::Write::write_all(&mut std::io::stderr().lock(), line.as_bytes());
            ExitCode::from(e.downcast_ref::<Failed>().map_or(2, |f| f.code))
        }
    }
}

/// An error that ends the program with its own exit status (not 2): a run
/// that did happen and reported, but failed (`beatforce session`: 1).
#[derive(Debug)]
pub struct Failed {
    code: u8,
    message: String,
}

impl Failed {
    /// An error leaving with status `code`.
    pub fn new(code: u8, message: impl Into<String>) -> Self {
        Self {
            code,
            message: message.into(),
        }
    }
}

impl std::fmt::Display for Failed {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.message)
    }
}

impl std::error::Error for Failed {}

/// A process's whole `main`: parses the command line (help, version and
/// usage errors as [`parse_args`]), starts logging ([`init_logging`]), runs
/// `run` and leaves as [`finish`] says.
pub fn main<P: clap::Parser>(program: &str, run: impl FnOnce(&P) -> Result<()>) -> ExitCode {
    let cli = match parse_args::<P>() {
        Ok(cli) => cli,
        Err(code) => return code,
    };
    init_logging();
    finish(program, run(&cli))
}

/// An error and its causes on one line: line breaks and tabs become spaces,
/// and any other control character (a NUL, an escape sequence quoted from a
/// hostile file) is shown escaped, so the line cannot rewrite the terminal.
pub fn one_line(e: &anyhow::Error) -> String {
    let mut line = String::new();
    for c in format!("{e:#}").chars() {
        match c {
            '\n' | '\r' | '\t' => line.push(' '),
            c if c.is_control() => line.extend(c.escape_default()),
            c => line.push(c),
        }
    }
    line
}

/// `tracing` to stderr, filtered by `RUST_LOG` (default `info`), coloured
/// only on a terminal.
pub fn init_logging() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .init();
}

/// The flags every process of a session shares.
#[derive(clap::Args)]
pub struct SessionArgs {
    /// Scenario: a bundled name (paper-fig6, paper-fig7) or a TOML path.
    #[arg(long)]
    pub scenario: String,
    /// iceoryx2 session prefix (a-z, 0-9, _; at most 24 bytes).
    #[arg(long, default_value = "bf")]
    pub prefix: String,
    /// Simulated duration, s (overrides the scenario's).
    #[arg(long, value_name = "S")]
    pub duration: Option<f64>,
    /// Heart motion (overrides the scenario's): a recording (CSV t,x,y,z or
    /// MCAP), synthetic[:BPM[:HRV]] or none.
    #[arg(long, value_name = "SOURCE")]
    pub heart: Option<String>,
    /// Lockstep: follow the driver's simulated ticks one by one (stamps are
    /// simulated time) instead of running in real time.
    #[arg(long)]
    pub lockstep: bool,
}

impl SessionArgs {
    /// The scenario with `--duration` and `--heart` applied and validated.
    pub fn scenario(&self) -> Result<Scenario> {
        let mut scenario = Scenario::load(&self.scenario)?;
        if let Some(d) = self.duration {
            scenario.duration_s = d;
            scenario.validate("--duration")?;
        }
        if let Some(h) = &self.heart {
            scenario.heart.source = h.clone();
            scenario.validate("--heart")?;
        }
        Ok(scenario)
    }
}

/// A flag that SIGINT and SIGTERM set (the process's only signal handler;
/// iceoryx2's own handling stays disabled).
pub fn stop_on_signal() -> Result<Arc<AtomicBool>> {
    let stop = Arc::new(AtomicBool::new(false));
    let flag = Arc::clone(&stop);
    ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst))
        .context("cannot install the SIGINT/SIGTERM handler")?;
    Ok(stop)
}

/// How long a lockstep process waits for its peer: to connect, and for each
/// tick's message (`config/d2m2-driver.toml`, `config/force-controller.toml`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Timeouts {
    /// Seconds to wait for the peer at start-up, (0, 3600].
    pub startup_timeout_s: f64,
    /// Seconds to wait for each tick's message, (0, 3600].
    pub tick_timeout_s: f64,
}

impl Default for Timeouts {
    fn default() -> Self {
        Self {
            startup_timeout_s: 20.0,
            tick_timeout_s: 5.0,
        }
    }
}

impl Timeouts {
    /// Parses and validates `text` (`file` names it in errors).
    pub fn from_toml(text: &str, file: &str) -> Result<Self> {
        let t: Self = parse_toml(text, file)?;
        check_range(file, "startup_timeout_s", t.startup_timeout_s, 0.0, 3600.0)?;
        check_range(file, "tick_timeout_s", t.tick_timeout_s, 0.0, 3600.0)?;
        Ok(t)
    }

    /// Reads and validates the file at `path`, or the defaults without one.
    pub fn load(path: Option<&Path>) -> Result<Self> {
        load_toml(path, Self::from_toml)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_line_escapes_control_characters_quoted_from_a_hostile_file() {
        // Found by fuzz/fuzz_targets/relaxation_csv.rs: a cell of NUL bytes
        // was quoted raw into the error line (the relaxation and heart CSV
        // share the table reader).
        let data = b"t,x,y,z\n0,0,0,0\n0.04,0.0000049\0\0\x1b[2J,0,0\n";
        let e = beatforce_heart::HeartTrack::from_csv(data).unwrap_err();
        let line = one_line(&anyhow::Error::from(e).context("bad.csv"));
        assert!(
            line.starts_with("bad.csv: ")
                && line.ends_with(r"column `x`: `0.0000049\u{0}\u{0}\u{1b}[2J` is not a number"),
            "{line}"
        );
        let e = anyhow::anyhow!("a\r\nb\tc");
        assert_eq!(one_line(&e), "a  b c");
    }

    #[test]
    fn the_shipped_files_are_the_defaults() {
        // The processes whose config file is exactly a `Timeouts` (the
        // console checks its own file too).
        for (name, text) in [
            (
                "force-controller.toml",
                include_str!("../../../config/force-controller.toml"),
            ),
            (
                "davinci-tracker.toml",
                include_str!("../../../config/davinci-tracker.toml"),
            ),
            (
                "heart-estimator.toml",
                include_str!("../../../config/heart-estimator.toml"),
            ),
        ] {
            assert_eq!(
                Timeouts::from_toml(text, name).unwrap(),
                Timeouts::default(),
                "{name}"
            );
        }
    }

    #[test]
    fn unknown_keys_and_bad_values_are_one_line_errors() {
        for (text, needle) in [
            ("tick_timeout = 1.0", "unknown field `tick_timeout`"),
            (
                "tick_timeout_s = -1.0",
                "x.toml: tick_timeout_s = -1 is out of range (0, 3600]",
            ),
            ("tick_timeout_s = \"fast\"", "x.toml: "),
            ("idle_timeout_s = 3.0", "unknown field `idle_timeout_s`"),
            (
                "startup_timeout_s = 0.0",
                "x.toml: startup_timeout_s = 0 is out of range (0, 3600]",
            ),
            (
                "startup_timeout_s = -5.0",
                "x.toml: startup_timeout_s = -5 is out of range (0, 3600]",
            ),
            (
                "tick_timeout_s = 4000.0",
                "x.toml: tick_timeout_s = 4000 is out of range (0, 3600]",
            ),
            (
                "tick_timeout_s = nan",
                "x.toml: tick_timeout_s = NaN is out of range (0, 3600]",
            ),
        ] {
            let err = Timeouts::from_toml(text, "x.toml").unwrap_err().to_string();
            assert!(err.contains(needle), "{text}: {err}");
            assert!(!err.contains('\n'), "{err}");
        }
        assert_eq!(
            Timeouts::from_toml("tick_timeout_s = 1.0", "x")
                .unwrap()
                .tick_timeout_s,
            1.0
        );
    }
}
