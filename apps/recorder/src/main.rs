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
//! * **Killed at any instant, the file still reads up to its last flushed
//!   chunk**: the open chunk is closed and written to the file every
//!   `flush_interval_s` (default 0.25 s) and whenever it reaches
//!   `chunk_max_messages` (default 4096) or 1 MiB, each flushed chunk is
//!   `fdatasync`ed by a background thread (`sync_chunks`, default on), and
//!   `beatforce replay FILE.mcap.partial --recover` (or
//!   `beatforce_recording::Recording::read_recovered`) reads what a killed
//!   recorder left. A kill loses at most the last `flush_interval_s` +
//!   `drain_period_s` of samples (those still in its memory or its
//!   subscriber buffers).
//! * **A leftover `FILE.mcap.partial` is never overwritten**: on start it is
//!   moved to `FILE.mcap.1.partial` (the first free `.<n>.partial`) and the
//!   move is logged and reported (`details.moved_aside`), so a recorder
//!   restarted after a crash records on without destroying the first part.
//!   Before opening its ports it cleans up the session's dead nodes (its
//!   predecessor's): in lockstep, publishers blocked on the dead recorder's
//!   full buffers go on from there.
//! * **Survives every publisher**: a publisher that exits or is killed only
//!   ends its stream. Its samples up to its death are recorded (iceoryx2
//!   keeps a departed publisher's undelivered samples receivable); the
//!   others go on with no loss. A restarted publisher (a new iceoryx2
//!   publisher, its `seq` starting again at 1) is recorded as it connects;
//!   the per-publisher sequence check starts afresh for it, so the restart
//!   is no loss. A sample the file format refuses (e.g. a heartbeat of
//!   another process kind) is counted as rejected, never fatal.
//! * It runs until SIGINT/SIGTERM (the supervisor stops it after every other
//!   process has exited), then drains once more, finishes the file and
//!   prints one `ProcessReport` line: `received` per channel (`accepted` =
//!   samples written, `lost` = sequence gaps within one publisher's stream),
//!   its heartbeat under `published`, and `details`:
//!   `{"path", "recorded": {channel: count}, "bytes", "chunks",
//!   "moved_aside": PATH|null, "channels": {channel: {"publishers",
//!   "publishers_left", "missed_at_join", "refused"}}, "processes": [{"kind",
//!   "pid", "heartbeats", "end"}]}` — per channel, `publishers` is how many
//!   publisher streams were recorded (a restart adds one), `publishers_left`
//!   how often the channel's publisher count fell while recording (a clean
//!   exit, or a killed process once its node was cleaned up),
//!   `missed_at_join` the samples each stream had sent before its first
//!   recorded one (0 unless the recorder itself joined late); per process
//!   pid seen in heartbeats, `end` is `stopped` (said goodbye), `died` (its
//!   node is dead or gone without a goodbye: killed) or `alive` (still
//!   running when the recorder stopped).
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
use beatforce_app::{
    Beat, ProcessReport, SessionArgs, TrackingArgs, check_range, check_range_closed,
};
use beatforce_control::LawKind;
use beatforce_ipc::{
    Channel, ConsoleCommand, ControllerState, HeartEstimate, HeartTruth, Heartbeat, JointState,
    JointTorqueCommand, ProcessKind, ProcessState, ReceiveStats, Session, Subscriber,
    SubscriberOptions, TipWrench, TrackerStatus, TrackingSample, monotonic_now_ns,
};
use beatforce_recording::{
    Recorded, RecordedDesiredForce, RecordedHeartFeed, RecordingError, RecordingWriter,
    SessionMeta, WriterOptions, partial_path,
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
    /// Recorder settings (TOML: drain_period_s, startup_timeout_s,
    /// flush_interval_s, chunk_max_messages, sync_chunks; see
    /// config/recorder.toml); default: drain_period_s = 0.02,
    /// startup_timeout_s = 20, flush_interval_s = 0.25, chunk_max_messages =
    /// 4096, sync_chunks = true.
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
    /// Seconds (wall clock) between flushes of the open chunk to the file,
    /// (0, 10]: a kill loses at most this much (plus one drain period).
    flush_interval_s: f64,
    /// A chunk is also flushed once it holds this many messages, [1, 1e6].
    chunk_max_messages: u64,
    /// `fdatasync` every flushed chunk in a background thread.
    sync_chunks: bool,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            drain_period_s: 0.02,
            startup_timeout_s: 20.0,
            flush_interval_s: 0.25,
            chunk_max_messages: 4096,
            sync_chunks: true,
        }
    }
}

impl Config {
    fn from_toml(text: &str, file: &str) -> Result<Self> {
        let c: Self = beatforce_app::parse_toml(text, file)?;
        check_range(file, "drain_period_s", c.drain_period_s, 0.0, 0.1)?;
        check_range(file, "startup_timeout_s", c.startup_timeout_s, 0.0, 3600.0)?;
        check_range(file, "flush_interval_s", c.flush_interval_s, 0.0, 10.0)?;
        check_range_closed(
            file,
            "chunk_max_messages",
            c.chunk_max_messages as f64,
            1.0,
            1e6,
        )?;
        Ok(c)
    }

    fn writer_options(&self) -> WriterOptions {
        WriterOptions {
            chunk_max_messages: self.chunk_max_messages,
            sync_chunks: self.sync_chunks,
            ..WriterOptions::default()
        }
    }

    fn load(path: Option<&Path>) -> Result<Self> {
        beatforce_app::load_toml(path, Self::from_toml)
    }
}

/// What the recorder saw of one channel besides its samples.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
struct ChannelLog {
    /// Publisher streams recorded: a `seq` not above the previous one can
    /// only come from another publisher (the validator rejects it from the
    /// same one, and a channel has one publisher at a time), i.e. a
    /// restarted process.
    publishers: u64,
    /// `seq` of the last sample recorded.
    last_seq: Option<u64>,
    /// Samples each stream had sent before its first recorded one.
    missed_at_join: u64,
    /// Samples the validator accepted and the file format refused.
    refused: u64,
    /// Connected publishers at the last drain.
    connected: usize,
    /// Times the connected count fell.
    publishers_left: u64,
}

impl ChannelLog {
    fn observe(&mut self, seq: u64) {
        if self.last_seq.is_none_or(|last| seq <= last) {
            self.publishers += 1;
            self.missed_at_join += seq.saturating_sub(1);
        }
        self.last_seq = Some(seq);
    }

    fn connected_now(&mut self, n: usize) {
        if n < self.connected {
            self.publishers_left += (self.connected - n) as u64;
        }
        self.connected = n;
    }
}

/// One process (pid) seen in the heartbeats.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct ProcessSeen {
    kind: ProcessKind,
    pid: u32,
    heartbeats: u64,
    said_goodbye: bool,
}

fn note_heartbeat(hb: &Heartbeat, seen: &mut Vec<ProcessSeen>) {
    let Some(kind) = hb.kind() else { return };
    let i = match seen.iter().position(|p| p.pid == hb.pid && p.kind == kind) {
        Some(i) => i,
        None => {
            seen.push(ProcessSeen {
                kind,
                pid: hb.pid,
                heartbeats: 0,
                said_goodbye: false,
            });
            seen.len() - 1
        }
    };
    seen[i].heartbeats += 1;
    seen[i].said_goodbye = hb.state() == Some(ProcessState::Stopping);
}

/// One channel's subscriber, whatever its type.
trait Tap {
    fn channel(&self) -> Channel;
    /// Writes every waiting valid sample; returns how many were written.
    /// Only an I/O or MCAP failure of the file is an error.
    fn drain(
        &mut self,
        now_ns: u64,
        out: &mut RecordingWriter,
        seen: &mut Vec<ProcessSeen>,
    ) -> Result<u64>;
    /// The validator's counters, samples the format refused moved from
    /// accepted to rejected (so `accepted` = written).
    fn stats(&self) -> ReceiveStats;
    fn log(&self) -> &ChannelLog;
    fn publisher_count(&self) -> usize;
}

struct Port<T: Recorded> {
    sub: Subscriber<T>,
    log: ChannelLog,
    /// Called with every sample written (the heartbeats' bookkeeping).
    on_sample: fn(&T, &mut Vec<ProcessSeen>),
}

impl<T: Recorded> Tap for Port<T> {
    fn channel(&self) -> Channel {
        self.sub.channel()
    }
    fn drain(
        &mut self,
        now_ns: u64,
        out: &mut RecordingWriter,
        seen: &mut Vec<ProcessSeen>,
    ) -> Result<u64> {
        let mut n = 0;
        while let Some(m) = self.sub.try_receive(now_ns)? {
            self.log.observe(m.stamp().seq);
            match out.write(self.sub.channel(), &m) {
                Ok(()) => {
                    (self.on_sample)(&m, seen);
                    n += 1;
                }
                Err(e @ RecordingError::Refused { .. }) => {
                    self.log.refused += 1;
                    if self.log.refused == 1 {
                        tracing::warn!("{e} (counted as rejected; further ones not logged)");
                    }
                }
                Err(e) => return Err(e.into()),
            }
        }
        self.log.connected_now(self.sub.publisher_count());
        Ok(n)
    }
    fn stats(&self) -> ReceiveStats {
        let mut s = self.sub.stats();
        s.accepted -= self.log.refused.min(s.accepted);
        s.rejects.out_of_range += self.log.refused;
        s
    }
    fn log(&self) -> &ChannelLog {
        &self.log
    }
    fn publisher_count(&self) -> usize {
        self.sub.publisher_count()
    }
}

fn tap<T: Recorded>(
    session: &Session,
    channel: Channel,
    on_sample: fn(&T, &mut Vec<ProcessSeen>),
) -> Result<Box<dyn Tap>> {
    let sub = session
        .subscriber::<T>(channel, SubscriberOptions::recorder(channel))
        .with_context(|| format!("cannot subscribe to {channel}"))?;
    Ok(Box::new(Port {
        sub,
        log: ChannelLog::default(),
        on_sample,
    }))
}

fn subscribe(session: &Session, channel: Channel) -> Result<Box<dyn Tap>> {
    match channel {
        Channel::D2m2MeasuredJs => tap::<JointState>(session, channel, |_, _| {}),
        Channel::D2m2MeasuredCf => tap::<TipWrench>(session, channel, |_, _| {}),
        Channel::D2m2ServoJf => tap::<JointTorqueCommand>(session, channel, |_, _| {}),
        Channel::DavinciMeasuredCp => tap::<TrackingSample>(session, channel, |_, _| {}),
        Channel::DavinciOperatingState => tap::<TrackerStatus>(session, channel, |_, _| {}),
        Channel::HeartMeasuredCp => tap::<HeartTruth>(session, channel, |_, _| {}),
        Channel::HeartEstimate => tap::<HeartEstimate>(session, channel, |_, _| {}),
        Channel::ConsoleSetpointCp => tap::<ConsoleCommand>(session, channel, |_, _| {}),
        Channel::ControllerOperatingState => tap::<ControllerState>(session, channel, |_, _| {}),
        Channel::Heartbeat(_) => tap::<Heartbeat>(session, channel, note_heartbeat),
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

fn drain_all(
    taps: &mut [Box<dyn Tap>],
    out: &mut RecordingWriter,
    seen: &mut Vec<ProcessSeen>,
) -> Result<u64> {
    let now_ns = monotonic_now_ns();
    let mut n = 0;
    for t in taps.iter_mut() {
        n += t.drain(now_ns, out, seen)?;
    }
    Ok(n)
}

/// How each process seen ended, from its goodbye and a node scan.
fn process_ends(session: &Session, seen: &[ProcessSeen]) -> serde_json::Value {
    let scan = match session.scan_nodes() {
        Ok(s) => Some(s),
        Err(e) => {
            tracing::warn!("cannot scan the session's nodes: {e}");
            None
        }
    };
    let list: Vec<_> = seen
        .iter()
        .map(|p| {
            let end = match (&scan, p.said_goodbye) {
                (_, true) => "stopped",
                (Some(s), false) if s.is_alive(p.pid) => "alive",
                (Some(_), false) => "died",
                (None, false) => "unknown",
            };
            serde_json::json!({
                "kind": p.kind.name(),
                "pid": p.pid,
                "heartbeats": p.heartbeats,
                "end": end,
            })
        })
        .collect();
    serde_json::Value::Array(list)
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
    // A recorder restarted after a crash: clean up what its predecessor's
    // dead node left (waiting for another process cleaning it already)
    // before opening any port, so that no service is removed from under the
    // new ports and lockstep publishers blocked on the dead subscriber's
    // full buffers are released.
    match session.cleanup_dead_nodes() {
        Ok(c) if c.cleaned + c.failed > 0 => {
            tracing::warn!(
                cleaned = c.cleaned,
                failed = c.failed,
                "dead nodes of the session"
            )
        }
        Ok(_) => {}
        Err(e) => tracing::warn!("cannot clean up dead nodes: {e}"),
    }
    let mut beat = Beat::new(&session, ProcessKind::Recorder)?;
    let mut taps = Channel::ALL
        .iter()
        .map(|c| subscribe(&session, *c))
        .collect::<Result<Vec<_>>>()?;
    let mut out = RecordingWriter::create_with(&cli.out, &meta, cfg.writer_options())?;
    let moved_aside = out.moved_aside().map(|p| p.display().to_string());
    if let Some(p) = &moved_aside {
        tracing::warn!(
            "an unfinished recording was in the way: moved to {p} (read it with `beatforce replay {p} --recover`)"
        );
    }
    beat.now(ProcessState::Running)?;
    tracing::info!(
        prefix = %cli.session.prefix,
        out = %cli.out.display(),
        channels = taps.len(),
        flush_interval_s = cfg.flush_interval_s,
        "recording"
    );

    let own = Channel::Heartbeat(ProcessKind::Recorder);
    let period = Duration::from_secs_f64(cfg.drain_period_s);
    let flush_interval = Duration::from_secs_f64(cfg.flush_interval_s);
    let started = Instant::now();
    let startup_deadline = started + Duration::from_secs_f64(cfg.startup_timeout_s);
    let mut seen_peer = false;
    let mut next = started;
    let mut last_flush = started;
    let mut written = 0u64;
    let mut seen = Vec::new();
    loop {
        written += drain_all(&mut taps, &mut out, &mut seen)?;
        if out.unflushed() > 0 && last_flush.elapsed() >= flush_interval {
            out.flush()?;
            last_flush = Instant::now();
        }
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
    written += drain_all(&mut taps, &mut out, &mut seen)?;
    let summary = out.finish()?;
    tracing::info!(written, bytes = summary.bytes, chunks = summary.chunks, path = %summary.path.display(), "finished");

    let mut report = ProcessReport::new("recorder");
    report.interrupted = true;
    report.published(beat.channel(), beat.sent());
    let mut channels = serde_json::Map::new();
    for t in &taps {
        report.received(t.channel(), t.stats());
        let log = t.log();
        channels.insert(
            t.channel().name().to_owned(),
            serde_json::json!({
                "publishers": log.publishers,
                "publishers_left": log.publishers_left,
                "missed_at_join": log.missed_at_join,
                "refused": log.refused,
            }),
        );
    }
    report.details = serde_json::json!({
        "path": summary.path.display().to_string(),
        "recorded": summary.recorded,
        "bytes": summary.bytes,
        "chunks": summary.chunks,
        "moved_aside": moved_aside,
        "channels": channels,
        "processes": process_ends(&session, &seen),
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
            (
                "flush_interval_s = 11",
                "r.toml: flush_interval_s = 11 is out of range (0, 10]",
            ),
            (
                "chunk_max_messages = 0",
                "r.toml: chunk_max_messages = 0 is out of range [1, 1000000]",
            ),
            ("sync_chunks = 1", "sync_chunks"),
        ] {
            let e = Config::from_toml(text, "r.toml").unwrap_err().to_string();
            assert!(e.contains(needle) && !e.contains('\n'), "{e}");
        }
    }

    #[test]
    fn the_config_reaches_the_writer() {
        let c =
            Config::from_toml("chunk_max_messages = 10\nsync_chunks = false", "r.toml").unwrap();
        let w = c.writer_options();
        assert_eq!((w.chunk_max_messages, w.sync_chunks), (10, false));
        assert_eq!(w.chunk_max_bytes, WriterOptions::default().chunk_max_bytes);
    }

    #[test]
    fn channel_log_counts_publisher_streams_and_departures() {
        let mut log = ChannelLog::default();
        for seq in 1..=5 {
            log.observe(seq);
        }
        assert_eq!((log.publishers, log.missed_at_join), (1, 0));
        log.connected_now(1);
        // A restarted publisher starts again at 1: a new stream, no loss.
        log.connected_now(0);
        log.observe(1);
        log.observe(2);
        log.connected_now(1);
        assert_eq!((log.publishers, log.publishers_left), (2, 1));
        // A recorder joining late sees a first seq above 1.
        let mut late = ChannelLog::default();
        late.observe(40);
        late.observe(41);
        assert_eq!((late.publishers, late.missed_at_join), (1, 39));
    }

    #[test]
    fn heartbeats_are_tallied_per_pid() {
        let mut seen = Vec::new();
        let hb = |pid, state| Heartbeat::new(1, ProcessKind::Console, pid, state);
        note_heartbeat(&hb(10, ProcessState::Running), &mut seen);
        note_heartbeat(&hb(10, ProcessState::Running), &mut seen);
        note_heartbeat(&hb(11, ProcessState::Running), &mut seen);
        note_heartbeat(&hb(11, ProcessState::Stopping), &mut seen);
        assert_eq!(seen.len(), 2);
        assert_eq!((seen[0].heartbeats, seen[0].said_goodbye), (2, false));
        assert_eq!((seen[1].heartbeats, seen[1].said_goodbye), (2, true));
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

#[cfg(test)]
mod hostile_config;
