//! `davinci-tracker`: the da Vinci endoscope tracking of the heart surface,
//! emulated on the plant's clock. It replays the scenario's heart motion (a
//! recording, or the synthetic heart) through the tracking emulation that
//! `beatforce simulate --heart-estimated` runs in process —
//! `beatforce_sim::tracking_emulation(&scenario, source.truth(),
//! source.tracked(), tracking.tracker(&source, scenario.seed))` — and
//! publishes what it delivers as the tracking stream of the session.
//!
//! # Protocol (notes/session-protocol.md, step 2)
//!
//! The clock is the driver's servo tick `d2m2/measured_js` (`JointState {
//! step: n }`, stamp `s_n`), followed with `beatforce_app::TickFollower`:
//! in lockstep every tick in order (stamps are simulated time
//! `tick_ns(n)`), in real time the newest tick. For tick `n`, at science time
//! `t_n = tick_time_s(scenario, n)`:
//!
//! 1. every sample the tracker has delivered by `t_n` (`tracker.poll(t_n)`,
//!    in arrival order) goes out on `davinci/measured_cp` as
//!    `TrackingSample { capture_ns = s_n − round((t_n − capture_time_s)·1e9),
//!    position, valid = 1 }`;
//! 2. then, always, one `davinci/operating_state` `TrackerStatus(s_n, n,
//!    samples sent so far, frames captured, frames dropped)`: the
//!    estimator's barrier (whoever has it has that tick's samples too).
//!
//! Start-up: the heartbeat (`davinci_tracker/heartbeat`) says `Starting`,
//! every port is created, then it says `Running`; the tracker then waits up
//! to `startup_timeout_s` (`--config`, default 20 s) for the first tick.
//! Once running, a gap of more than `tick_timeout_s` (default 5 s) between
//! ticks is an error. The run ends when the driver's publisher leaves
//! (`Tick::Ended`) or on SIGINT/SIGTERM.
//!
//! At exit it prints one JSON line on stdout (`beatforce_app::ProcessReport`:
//! published `davinci/measured_cp`, `davinci/operating_state` and its
//! heartbeat; received `d2m2/measured_js`; details `samples`, `captured`,
//! `dropped`, `ticks`). Logs go to stderr.
//!
//! Exit status: 0 when the driver ended the session, and on SIGINT/SIGTERM
//! (the report then says `"interrupted": true`); 2 on any error (bad flag,
//! bad config, a heart source of `none`, no driver within the timeouts, a
//! lockstep tick out of order), with one line on stderr and nothing on
//! stdout.

use anyhow::{Context, Result, bail};
use beatforce_app::{Beat, ProcessReport, SessionArgs, TickFollower, Timeouts, TrackingArgs};
use beatforce_heart::HeartSource;
use beatforce_ipc::{Channel, ProcessKind, ProcessState, TrackerStatus, TrackingSample};
use beatforce_sim::{tick_ns, tick_time_s, tracking_emulation};
use clap::Parser;
use std::path::PathBuf;
use std::process::ExitCode;

/// davinci-tracker: the emulated da Vinci tracking of the scenario's heart
/// motion, published on the driver's tick over iceoryx2.
///
/// Exit status: 0 on success (and on SIGINT/SIGTERM), 2 on any failure (one
/// line on stderr). `--estimator` and `--blend-s` are accepted (the flags are
/// shared with the estimator) but unused here.
#[derive(Parser)]
#[command(name = "davinci-tracker", version, about, long_about = None)]
struct Cli {
    #[command(flatten)]
    session: SessionArgs,
    #[command(flatten)]
    tracking: TrackingArgs,
    /// Tracker settings (TOML, see config/davinci-tracker.toml); default:
    /// the built-in values, equal to that file's.
    #[arg(long, value_name = "PATH")]
    config: Option<PathBuf>,
}

/// What the loop counted.
#[derive(Debug, Default)]
struct Counts {
    ticks: u64,
    samples: u64,
    captured: u64,
    dropped: u64,
    interrupted: bool,
}

fn run(cli: &Cli) -> Result<()> {
    let cfg = Timeouts::load(cli.config.as_deref())?;
    let scenario = cli.session.scenario()?;
    // Its errors name the source.
    let source = HeartSource::load(&scenario.heart.source, scenario.seed)?;
    let Some(tracked) = source.tracked() else {
        bail!("the heart source is none: there is nothing to track (give --heart)");
    };
    let mut tracker = tracking_emulation(
        &scenario,
        source.truth(),
        tracked,
        cli.tracking.tracker(&source, scenario.seed),
    )
    .context("tracking emulation")?;
    let stop = beatforce_app::stop_on_signal()?;

    let prefix = cli.session.prefix.as_str();
    let session = beatforce_app::open_session(prefix, "davinci_tracker", cli.session.lockstep)?;
    let mut beat = Beat::new(&session, ProcessKind::DavinciTracker)?;
    let mut follower = TickFollower::new(&session, cli.session.lockstep, tick_ns(&scenario, 1))?;
    let mut cp_pub = session.publisher::<TrackingSample>(Channel::DavinciMeasuredCp)?;
    let mut st_pub = session.publisher::<TrackerStatus>(Channel::DavinciOperatingState)?;
    beat.now(ProcessState::Running)?;
    tracing::info!(
        prefix,
        scenario = %scenario.name,
        heart = %scenario.heart.source,
        lockstep = cli.session.lockstep,
        "waiting for the driver"
    );

    let mut counts = Counts::default();
    let followed = beatforce_app::follow(
        &mut follower,
        &mut beat,
        &stop,
        &cfg,
        "driver tick",
        prefix,
        |js, ticks| {
            if ticks == 0 {
                tracing::info!(step = js.step, "first tick: tracking");
            }
            let n = usize::try_from(js.step).context("tick step out of range")?;
            let t_n = tick_time_s(&scenario, n);
            let s_n = js.stamp.capture_ns;
            while let Some(s) = tracker.poll(t_n) {
                let sample = TrackingSample::new(
                    beatforce_app::wire_time_ns(s_n, t_n, s.capture_time_s),
                    s.position_m.into(),
                    true,
                );
                cp_pub
                    .send(&sample)
                    .with_context(|| format!("tracking sample at tick {n}"))?;
                counts.samples += 1;
            }
            let stats = tracker.stats();
            counts.captured = stats.captured;
            counts.dropped = stats.dropped;
            st_pub
                .send(&TrackerStatus::new(
                    s_n,
                    js.step,
                    counts.samples,
                    stats.captured,
                    stats.dropped,
                ))
                .with_context(|| format!("tracker status at tick {n}"))?;
            Ok(())
        },
    )?;
    counts.ticks = followed.ticks;
    counts.interrupted = followed.interrupted;
    tracing::info!(
        ticks = counts.ticks,
        samples = counts.samples,
        interrupted = counts.interrupted,
        "done"
    );

    let mut report = ProcessReport::new("davinci-tracker");
    report
        .published(Channel::DavinciMeasuredCp, cp_pub.sent())
        .published(Channel::DavinciOperatingState, st_pub.sent())
        .published(beat.channel(), beat.sent())
        .received(Channel::D2m2MeasuredJs, follower.stats());
    report.interrupted = counts.interrupted;
    report.details = serde_json::json!({
        "samples": counts.samples,
        "captured": counts.captured,
        "dropped": counts.dropped,
        "ticks": counts.ticks,
    });
    report.print()
}

fn main() -> ExitCode {
    beatforce_app::main::<Cli>("davinci-tracker", run)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_flags_parse() {
        let cli = Cli::try_parse_from([
            "davinci-tracker",
            "--scenario",
            "paper-fig7",
            "--lockstep",
            "--latency-ms",
            "80",
            "--config",
            "x.toml",
        ])
        .unwrap();
        assert!(cli.session.lockstep);
        assert_eq!(cli.tracking.latency_ms, 80.0);
        assert_eq!(cli.config.as_deref(), Some(std::path::Path::new("x.toml")));
        assert!(
            Cli::try_parse_from(["davinci-tracker"]).is_err(),
            "--scenario is required"
        );
    }
}
