//! `recorder`: records every channel of a beatforce session into one MCAP
//! file (the `beatforce-recording` format), for Foxglove and for
//! `beatforce replay`.
//!
//! The supervisor starts it first with the session's flags
//! (`--scenario … --prefix … [--duration] [--heart] [--lockstep]
//! --controller LAW --heart-input … --desired-force … <tracking flags>
//! --out FILE.mcap`); it writes them as the `beatforce.session` metadata.
//!
//! ## Invariants
//!
//! * **Running means subscribed**: it beats `Running` only once a
//!   subscriber exists on every [`Channel::ALL`] entry (its own heartbeat
//!   included), each with [`SubscriberOptions::recorder`] (the largest buffer,
//!   512 samples ≈ 358 ms on the 1.4 kHz channels; no deadline).
//! * **No sample lost by the recorder**: every `drain_period_s` (default
//!   0.02 s, at most 0.1 s) it drains every subscriber oldest-first and
//!   writes each sample; between drains it sleeps until the next absolute
//!   drain instant (no spinning). Samples lost anyway show as `lost` in its
//!   report (sequence gaps), never silently.
//! * **Never a file that claims to be complete when it is not**: it writes
//!   `FILE.mcap.partial` and renames it to `FILE.mcap` after the final drain,
//!   once the MCAP summary is written and synced. A write error is fatal
//!   (one line on stderr, exit 2) and leaves only the `.partial` file.
//! * It runs until SIGINT/SIGTERM (the supervisor stops it after every other
//!   process has exited), then drains once more, finishes the file and
//!   prints one `ProcessReport` line: `received` per channel (`accepted` =
//!   samples written), its heartbeat under `published`, and `details`
//!   `{"path", "recorded": {channel: count}, "bytes"}`.
//! * If no other process publishes anything within `startup_timeout_s` of
//!   its `Running` beat, it gives up (exit 2, no file).
//!
//! ## Example
//!
//! ```text
//! recorder --scenario paper-fig6 --prefix run1 --lockstep --controller kb-dob \
//!     --heart-input estimate --desired-force console --out run1.mcap
//! ```

use anyhow::{Context, Result, bail};
use beatforce_app::{Beat, ProcessReport, SessionArgs, TrackingArgs, check_range};
use beatforce_control::LawKind;
use beatforce_ipc::{
    Channel, ConsoleCommand, ControllerState, HeartEstimate, HeartTruth, Heartbeat, JointState,
    JointTorqueCommand, ProcessKind, ProcessState, ReceiveStats, Session, Subscriber,
    SubscriberOptions, TipWrench, TrackerStatus, TrackingSample, monotonic_now_ns,
};
use beatforce_recording::{
    Recorded, RecordedDesiredForce, RecordedHeartFeed, RecordingWriter, SessionMeta, partial_path,
};
use clap::Parser;
use serde::Deserialize;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

/// recorder: every channel of a beatforce session into one MCAP file.
///
/// Runs until SIGINT/SIGTERM, then finishes the file and prints one JSON
/// report line. Exit status: 0 on success, 2 on any failure (one line on
/// stderr).
#[derive(Parser)]
#[command(name = "recorder", version, about, long_about = None)]
struct Cli {
    #[command(flatten)]
    session: SessionArgs,
    /// The session's control law (recorded for replay): kb-dob (default),
    /// paper, paper-eq11, elastic, pi.
    #[arg(long, value_name = "LAW")]
    controller: Option<String>,
    /// The heart input the session's controller uses: estimate, truth or none.
    #[arg(long, value_name = "FEED", default_value = "estimate")]
    heart_input: String,
    /// Where the session's desired force comes from: console or scenario.
    #[arg(long, value_name = "SOURCE", default_value = "console")]
    desired_force: String,
    #[command(flatten)]
    tracking: TrackingArgs,
    /// The recording to write (FILE.mcap; written as FILE.mcap.partial until
    /// finished).
    #[arg(long, value_name = "FILE.mcap")]
    out: PathBuf,
    /// Recorder settings (TOML: drain_period_s, startup_timeout_s); default:
    /// drain_period_s = 0.02, startup_timeout_s = 20.
    #[arg(long, value_name = "PATH")]
    config: Option<PathBuf>,
}

/// The recorder's settings file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct Config {
    /// Seconds between drains, (0, 0.1] (the 512-sample buffers hold 358 ms
    /// of the 1.4 kHz channels).
    drain_period_s: f64,
    /// Seconds after `Running` within which some other process must
    /// publish, (0, 3600].
    startup_timeout_s: f64,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            drain_period_s: 0.02,
            startup_timeout_s: 20.0,
        }
    }
}

impl Config {
    fn from_toml(text: &str, file: &str) -> Result<Self> {
        let c: Self = beatforce_app::parse_toml(text, file)?;
        check_range(file, "drain_period_s", c.drain_period_s, 0.0, 0.1)?;
        check_range(file, "startup_timeout_s", c.startup_timeout_s, 0.0, 3600.0)?;
        Ok(c)
    }

    fn load(path: Option<&Path>) -> Result<Self> {
        beatforce_app::load_toml(path, Self::from_toml)
    }
}

/// One channel's subscriber, whatever its type.
trait Tap {
    fn channel(&self) -> Channel;
    /// Writes every waiting valid sample; returns how many.
    fn drain(&mut self, now_ns: u64, out: &mut RecordingWriter) -> Result<u64>;
    fn stats(&self) -> ReceiveStats;
    fn publisher_count(&self) -> usize;
}

struct Port<T: Recorded>(Subscriber<T>);

impl<T: Recorded> Tap for Port<T> {
    fn channel(&self) -> Channel {
        self.0.channel()
    }
    fn drain(&mut self, now_ns: u64, out: &mut RecordingWriter) -> Result<u64> {
        let mut n = 0;
        while let Some(m) = self.0.try_receive(now_ns)? {
            out.write(self.0.channel(), &m)?;
            n += 1;
        }
        Ok(n)
    }
    fn stats(&self) -> ReceiveStats {
        self.0.stats()
    }
    fn publisher_count(&self) -> usize {
        self.0.publisher_count()
    }
}

fn tap<T: Recorded>(session: &Session, channel: Channel) -> Result<Box<dyn Tap>> {
    let sub = session
        .subscriber::<T>(channel, SubscriberOptions::recorder(channel))
        .with_context(|| format!("cannot subscribe to {channel}"))?;
    Ok(Box::new(Port(sub)))
}

fn subscribe(session: &Session, channel: Channel) -> Result<Box<dyn Tap>> {
    match channel {
        Channel::D2m2MeasuredJs => tap::<JointState>(session, channel),
        Channel::D2m2MeasuredCf => tap::<TipWrench>(session, channel),
        Channel::D2m2ServoJf => tap::<JointTorqueCommand>(session, channel),
        Channel::DavinciMeasuredCp => tap::<TrackingSample>(session, channel),
        Channel::DavinciOperatingState => tap::<TrackerStatus>(session, channel),
        Channel::HeartMeasuredCp => tap::<HeartTruth>(session, channel),
        Channel::HeartEstimate => tap::<HeartEstimate>(session, channel),
        Channel::ConsoleSetpointCp => tap::<ConsoleCommand>(session, channel),
        Channel::ControllerOperatingState => tap::<ControllerState>(session, channel),
        Channel::Heartbeat(_) => tap::<Heartbeat>(session, channel),
    }
}

/// The session metadata the flags describe (validated).
fn session_meta(cli: &Cli) -> Result<SessionMeta> {
    // Validates the scenario and its overrides the way every process does.
    cli.session.scenario()?;
    let controller = match &cli.controller {
        Some(c) if LawKind::from_name(c).is_none() => {
            bail!("--controller {c}: unknown (kb-dob, paper, paper-eq11, elastic, pi)")
        }
        Some(c) => c.clone(),
        None => LawKind::SHIPPED.name().to_owned(),
    };
    cli.tracking.estimator()?;
    let heart_input = RecordedHeartFeed::from_name(&cli.heart_input).with_context(|| {
        format!(
            "--heart-input {}: unknown (estimate, truth, none)",
            cli.heart_input
        )
    })?;
    let desired_force = RecordedDesiredForce::from_name(&cli.desired_force).with_context(|| {
        format!(
            "--desired-force {}: unknown (console, scenario)",
            cli.desired_force
        )
    })?;
    let t = &cli.tracking;
    Ok(SessionMeta {
        scenario: cli.session.scenario.clone(),
        heart: cli.session.heart.clone(),
        duration_s: cli.session.duration,
        lockstep: cli.session.lockstep,
        controller,
        heart_input,
        desired_force,
        estimator: t.estimator.clone(),
        rate_hz: t.rate_hz,
        latency_ms: t.latency_ms,
        noise_mm: t.noise_mm,
        dropout: t.dropout,
        blend_s: t.blend_s,
        prefix: cli.session.prefix.clone(),
        beatforce_version: env!("CARGO_PKG_VERSION").to_owned(),
    })
}

fn drain_all(taps: &mut [Box<dyn Tap>], out: &mut RecordingWriter) -> Result<u64> {
    let now_ns = monotonic_now_ns();
    let mut n = 0;
    for t in taps.iter_mut() {
        n += t.drain(now_ns, out)?;
    }
    Ok(n)
}

fn run(cli: &Cli) -> Result<()> {
    let cfg = Config::load(cli.config.as_deref())?;
    let meta = session_meta(cli)?;
    if cli.out.as_os_str().is_empty() || cli.out.is_dir() {
        bail!("--out {}: not a file path", cli.out.display());
    }
    let stop = beatforce_app::stop_on_signal()?;
    let session =
        beatforce_app::open_session(&cli.session.prefix, "recorder", cli.session.lockstep)?;
    let mut beat = Beat::new(&session, ProcessKind::Recorder)?;
    let mut taps = Channel::ALL
        .iter()
        .map(|c| subscribe(&session, *c))
        .collect::<Result<Vec<_>>>()?;
    let mut out = RecordingWriter::create(&cli.out, &meta)?;
    beat.now(ProcessState::Running)?;
    tracing::info!(
        prefix = %cli.session.prefix,
        out = %cli.out.display(),
        channels = taps.len(),
        "recording"
    );

    let own = Channel::Heartbeat(ProcessKind::Recorder);
    let period = Duration::from_secs_f64(cfg.drain_period_s);
    let started = Instant::now();
    let startup_deadline = started + Duration::from_secs_f64(cfg.startup_timeout_s);
    let mut seen_peer = false;
    let mut next = started;
    let mut written = 0u64;
    loop {
        written += drain_all(&mut taps, &mut out)?;
        beat.tick(ProcessState::Running)?;
        if stop.load(Ordering::SeqCst) {
            break;
        }
        if !seen_peer {
            seen_peer = taps
                .iter()
                .any(|t| t.channel() != own && (t.publisher_count() > 0 || t.stats().accepted > 0));
            if !seen_peer && Instant::now() >= startup_deadline {
                drop(out);
                let _ = std::fs::remove_file(partial_path(&cli.out));
                bail!(
                    "no process published on prefix {} within {} s (startup_timeout_s)",
                    cli.session.prefix,
                    cfg.startup_timeout_s
                );
            }
        }
        // Absolute drain instants; after an overrun, start again from now.
        next += period;
        let now = Instant::now();
        if next <= now {
            next = now + period;
        }
        std::thread::sleep(next - now);
    }
    // The last beat first, so that the final drain records it too (its
    // heartbeat channel's published count then equals its recorded count).
    beat.goodbye();
    // Everything the others published before they exited is waiting: take it.
    written += drain_all(&mut taps, &mut out)?;
    let summary = out.finish()?;
    tracing::info!(written, bytes = summary.bytes, path = %summary.path.display(), "finished");

    let mut report = ProcessReport::new("recorder");
    report.interrupted = true;
    report.published(beat.channel(), beat.sent());
    for t in &taps {
        report.received(t.channel(), t.stats());
    }
    report.details = serde_json::json!({
        "path": summary.path.display().to_string(),
        "recorded": summary.recorded,
        "bytes": summary.bytes,
    });
    report.print()
}

fn main() -> ExitCode {
    beatforce_app::main::<Cli>("recorder", run)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn config_defaults_and_errors() {
        assert_eq!(Config::from_toml("", "r.toml").unwrap(), Config::default());
        assert_eq!(
            Config::from_toml(
                include_str!("../../../config/recorder.toml"),
                "recorder.toml"
            )
            .unwrap(),
            Config::default(),
            "the shipped file holds the defaults"
        );
        assert_eq!(
            Config::from_toml("drain_period_s = 0.05", "r.toml")
                .unwrap()
                .drain_period_s,
            0.05
        );
        for (text, needle) in [
            ("drain_period = 0.1", "unknown field `drain_period`"),
            (
                "drain_period_s = 0.5",
                "r.toml: drain_period_s = 0.5 is out of range (0, 0.1]",
            ),
            (
                "startup_timeout_s = 0",
                "r.toml: startup_timeout_s = 0 is out of range",
            ),
        ] {
            let e = Config::from_toml(text, "r.toml").unwrap_err().to_string();
            assert!(e.contains(needle) && !e.contains('\n'), "{e}");
        }
    }

    #[test]
    fn buffers_cover_many_drain_periods() {
        let max_drain_ns = 100_000_000u64;
        for c in Channel::ALL {
            let s = c.settings();
            let opts = SubscriberOptions::recorder(c);
            let buffer = opts.buffer_size.unwrap() as u64;
            assert!(buffer * s.nominal_period_ns >= 3 * max_drain_ns, "{c}");
        }
    }
}
