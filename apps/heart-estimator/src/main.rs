//! `heart-estimator`: the online heart-motion estimator of a session. It
//! runs the estimator `beatforce simulate --heart-estimated` runs in process
//! (`TrackingArgs::estimator`, `--estimator fourier-ekf` by default) on the
//! tracking stream of the `davinci-tracker`, and publishes, for every driver
//! tick, the heart motion predicted across the tracking latency to that
//! tick's instant.
//!
//! # Protocol (notes/session-protocol.md, step 3)
//!
//! The clock is the tracker's status `davinci/operating_state`
//! (`TrackerStatus { step: n }`, stamp `s_n`, one per driver tick, sent after
//! that tick's samples), followed with `beatforce_app::StepFollower`: in lockstep every status in order (step 0, 1, 2, …,
//! each validated at its own simulated instant `step · period_ns`; a skipped
//! step is an error), in real time the newest. For the status of tick `n`, at
//! science time `t_n = tick_time_s(scenario, n)`:
//!
//! 1. every waiting `davinci/measured_cp` `TrackingSample` is drained
//!    (oldest first; validated at `s_n` in lockstep, at the monotonic clock
//!    in real time) and fed to the estimator as `capture_time_s = t_n − (s_n −
//!    capture_ns)·1e-9` (the difference taken in i128: signed, exact),
//!    `arrival_time_s = t_n`;
//! 2. lockstep: the samples received so far must equal the status's
//!    `samples_sent` (else the error "lost tracking samples");
//! 3. `estimate(t_n)` goes out on `heart/estimate` as `HeartEstimate(s_n, x,
//!    ẋ, ẍ, position_std_m, newest_measurement_age_ns, converged,
//!    tracking_stale)`: the standard deviation is the largest of the three
//!    axes (1.0 m, the channel's bound, when not finite), the age is at most
//!    10 s (10 s before the first measurement). An estimate the channel
//!    would refuse (not finite, out of its bounds) is replaced by the
//!    unusable one: zero motion, 1.0 m, 10 s, not converged, stale.
//!
//! Start-up: the heartbeat (`heart_estimator/heartbeat`) says `Starting`,
//! every port is created (subscribers first), then it says `Running`; it
//! then waits up to `startup_timeout_s` (`--config`, default 20 s) for the
//! first status. Once running, a gap of more than `tick_timeout_s` (default
//! 5 s) is an error. The run ends when the tracker's status publisher leaves,
//! or on SIGINT/SIGTERM. Nothing is allocated per tick.
//!
//! At exit it prints one JSON line on stdout (`beatforce_app::ProcessReport`:
//! published `heart/estimate` and its heartbeat; received
//! `davinci/measured_cp`, `davinci/operating_state`; details `ticks`,
//! `updates` (samples fed to the estimator), `converged_at_s` (the first
//! `t_n` whose estimate was converged and not stale, or null),
//! `rejected_outliers`). Logs go to stderr.
//!
//! Exit status: 0 when the tracker ended the session, and on SIGINT/SIGTERM
//! (the report then says `"interrupted": true`); 2 on any error, with one
//! line on stderr and nothing on stdout.

use anyhow::{Context, Result, bail};
use beatforce_app::{Beat, ProcessReport, SessionArgs, StepFollower, Timeouts, TrackingArgs};
use beatforce_estimate::{Estimate, HeartEstimator};
use beatforce_ipc::{
    Bounds, Channel, HeartEstimate, Message, ProcessKind, ProcessState, Publisher, Subscriber,
    SubscriberOptions, TrackerStatus, TrackingSample, monotonic_now_ns,
};
use beatforce_sim::{Scenario, tick_ns, tick_time_s};
use clap::Parser;
use nalgebra::Vector3;
use std::path::PathBuf;
use std::process::ExitCode;

/// heart-estimator: the online heart-motion estimate of a session, one per
/// driver tick, from the da Vinci tracking stream over iceoryx2.
///
/// Exit status: 0 on success (and on SIGINT/SIGTERM), 2 on any failure (one
/// line on stderr). `--blend-s` is accepted (the flags are shared with the
/// controller) but unused here.
#[derive(Parser)]
#[command(name = "heart-estimator", version, about, long_about = None)]
struct Cli {
    #[command(flatten)]
    session: SessionArgs,
    #[command(flatten)]
    tracking: TrackingArgs,
    /// Estimator settings (TOML, see config/heart-estimator.toml); default:
    /// the built-in values, equal to that file's.
    #[arg(long, value_name = "PATH")]
    config: Option<PathBuf>,
}

/// The largest measurement age a `HeartEstimate` carries, ns (the channel's
/// bound).
const MAX_AGE_NS: u64 = 10_000_000_000;
/// The position standard deviation of an estimate that knows nothing, m
/// (the channel's bound).
const UNKNOWN_STD_M: f64 = 1.0;

/// A received tracking sample as the estimator takes it, on the tick of
/// science time `t_n` stamped `s_n`: captured at `t_n − (s_n −
/// capture_ns)·1e-9` (signed: a capture stamped after `s_n` is ahead of
/// `t_n`), arrived at `t_n`.
fn estimator_sample(s_n: u64, t_n: f64, m: &TrackingSample) -> beatforce_estimate::TrackingSample {
    beatforce_estimate::TrackingSample {
        capture_time_s: beatforce_app::science_time_s(s_n, t_n, m.stamp.capture_ns),
        arrival_time_s: t_n,
        position_m: Vector3::from(m.position_m),
    }
}

/// The wire estimate of `est` for the instant `s_n`; `None` if the channel
/// would refuse it (`bounds`).
fn wire_estimate(s_n: u64, est: &Estimate, bounds: &Bounds) -> Option<HeartEstimate> {
    let std_m = est.position_std_m.max();
    let std_m = if std_m.is_finite() {
        std_m.clamp(0.0, UNKNOWN_STD_M)
    } else {
        UNKNOWN_STD_M
    };
    let age_s = est.measurement_age_s;
    let age_ns = if age_s.is_finite() {
        ((age_s.max(0.0) * 1e9).round() as u64).min(MAX_AGE_NS)
    } else {
        MAX_AGE_NS
    };
    let msg = HeartEstimate::new(
        s_n,
        est.motion.position_m.into(),
        est.motion.velocity_m_s.into(),
        est.motion.acceleration_m_s2.into(),
        std_m,
        age_ns,
        est.converged,
        est.tracking_stale,
    )
    .with_heart_rate(
        est.heart_rate_hz
            .filter(|hz| (0.0..=beatforce_ipc::MAX_HEART_RATE_HZ).contains(hz))
            .unwrap_or(0.0),
    );
    msg.check_content(bounds).is_ok().then_some(msg)
}

/// The estimate that says "nothing usable" for the instant `s_n`.
fn unusable_estimate(s_n: u64) -> HeartEstimate {
    HeartEstimate::new(
        s_n,
        [0.0; 3],
        [0.0; 3],
        [0.0; 3],
        UNKNOWN_STD_M,
        MAX_AGE_NS,
        false,
        true,
    )
}

/// What the loop counted.
#[derive(Debug, Default)]
struct Counts {
    ticks: u64,
    received: u64,
    updates: u64,
    converged_at_s: Option<f64>,
    rejected_outliers: u64,
    unusable: u64,
    interrupted: bool,
}

/// The loop's state from tick to tick: the tracking input, the estimate
/// output, the estimator and what was counted.
struct Estimating<'a, E: HeartEstimator> {
    lockstep: bool,
    samples: Subscriber<TrackingSample>,
    est_pub: Publisher<HeartEstimate>,
    est_bounds: Bounds,
    estimator: &'a E,
    state: E::State,
    counts: Counts,
}

impl<E: HeartEstimator> Estimating<'_, E> {
    /// The tick of the tracker's `status` (the crate docs' steps 1 to 3);
    /// `ticks`: the ticks handled before it. Allocation-free (but for an
    /// error's message).
    fn on_status(&mut self, scenario: &Scenario, status: &TrackerStatus, ticks: u64) -> Result<()> {
        let counts = &mut self.counts;
        if ticks == 0 {
            tracing::info!(step = status.step, "first tracker status: estimating");
        }
        let n = usize::try_from(status.step).context("tracker step out of range")?;
        let t_n = tick_time_s(scenario, n);
        let s_n = status.stamp.capture_ns;
        let now_ns = if self.lockstep {
            s_n
        } else {
            monotonic_now_ns()
        };
        while let Some(m) = self.samples.try_receive(now_ns)? {
            counts.received += 1;
            if m.valid() == Some(true) {
                self.estimator
                    .update(&mut self.state, &estimator_sample(s_n, t_n, &m));
                counts.updates += 1;
            }
        }
        if self.lockstep && counts.received != status.samples_sent {
            bail!(
                "lockstep: lost tracking samples: {} received by tick {n}, the tracker sent {}",
                counts.received,
                status.samples_sent
            );
        }
        let est = self.estimator.estimate(&self.state, t_n);
        let msg = wire_estimate(s_n, &est, &self.est_bounds).unwrap_or_else(|| {
            counts.unusable += 1;
            unusable_estimate(s_n)
        });
        self.est_pub
            .send(&msg)
            .with_context(|| format!("heart estimate at tick {n}"))?;
        if counts.converged_at_s.is_none() && est.converged && !est.tracking_stale {
            counts.converged_at_s = Some(t_n);
            tracing::info!(t_s = t_n, "the estimate is usable");
        }
        counts.rejected_outliers = self.estimator.status(&self.state).rejected_outliers;
        Ok(())
    }
}

fn run(cli: &Cli) -> Result<()> {
    let cfg = Timeouts::load(cli.config.as_deref())?;
    let scenario = cli.session.scenario()?;
    let estimator = cli.tracking.estimator()?;
    // Validates the tracking flags as the tracker does (its errors name them).
    let latency_s = cli.tracking.latency_ms * 1e-3;
    if !(latency_s.is_finite() && (0.0..=10.0).contains(&latency_s)) {
        bail!(
            "--latency-ms {}: out of range [0, 10000]",
            cli.tracking.latency_ms
        );
    }
    let lockstep = cli.session.lockstep;
    let stop = beatforce_app::stop_on_signal()?;

    let prefix = cli.session.prefix.as_str();
    let session = beatforce_app::open_session(prefix, "heart_estimator", lockstep)?;
    let mut beat = Beat::new(&session, ProcessKind::HeartEstimator)?;
    // A sample is as old as the tracking latency when it goes out: the
    // channel's 250 ms deadline counts from there.
    let cp = Channel::DavinciMeasuredCp;
    let cp_bounds = cp.bounds();
    let cp_bounds =
        cp_bounds.with_max_age_ns(cp_bounds.max_age_ns + (latency_s * 1e9).round() as u64);
    let samples = session.subscriber::<TrackingSample>(
        cp,
        SubscriberOptions::new()
            .buffer_size(cp.settings().subscriber_max_buffer_size)
            .bounds(cp_bounds),
    )?;
    let mut statuses = StepFollower::<TrackerStatus>::on(
        &session,
        Channel::DavinciOperatingState,
        "tracker status of tick",
        lockstep,
        tick_ns(&scenario, 1),
    )?;
    let est_pub = session.publisher::<HeartEstimate>(Channel::HeartEstimate)?;
    let state = estimator.initial_state();
    beat.now(ProcessState::Running)?;
    tracing::info!(
        prefix,
        scenario = %scenario.name,
        estimator = estimator.name(),
        lockstep,
        "waiting for the tracker"
    );

    let mut tick = Estimating {
        lockstep,
        samples,
        est_pub,
        est_bounds: Channel::HeartEstimate.bounds(),
        estimator: &estimator,
        state,
        counts: Counts::default(),
    };
    let followed = beatforce_app::follow(
        &mut statuses,
        &mut beat,
        &stop,
        &cfg,
        "tracker status",
        prefix,
        |status, ticks| tick.on_status(&scenario, &status, ticks),
    )?;
    let Estimating {
        samples,
        est_pub,
        mut counts,
        ..
    } = tick;
    counts.ticks = followed.ticks;
    counts.interrupted = followed.interrupted;
    if counts.unusable > 0 {
        tracing::warn!(
            ticks = counts.unusable,
            "estimates outside the channel's bounds were sent as unusable"
        );
    }
    tracing::info!(
        ticks = counts.ticks,
        updates = counts.updates,
        interrupted = counts.interrupted,
        "done"
    );

    let mut report = ProcessReport::new("heart-estimator");
    report
        .published(Channel::HeartEstimate, est_pub.sent())
        .published(beat.channel(), beat.sent())
        .received(Channel::DavinciMeasuredCp, samples.stats())
        .received(Channel::DavinciOperatingState, statuses.stats());
    report.interrupted = counts.interrupted;
    report.details = serde_json::json!({
        "ticks": counts.ticks,
        "updates": counts.updates,
        "converged_at_s": counts.converged_at_s,
        "rejected_outliers": counts.rejected_outliers,
    });
    report.print()
}

fn main() -> ExitCode {
    beatforce_app::main::<Cli>("heart-estimator", run)
}

#[cfg(test)]
mod alloc_tests;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn samples_convert_to_the_estimators() {
        let m = TrackingSample::new(2_950_000_000, [1e-3, -2e-3, 3e-3], true);
        let s = estimator_sample(3_000_700_000, 3.0007, &m);
        assert!(
            (s.capture_time_s - 2.95).abs() < 1e-12,
            "{}",
            s.capture_time_s
        );
        assert_eq!(s.arrival_time_s, 3.0007);
        assert_eq!(s.position_m, Vector3::new(1e-3, -2e-3, 3e-3));
        // A capture stamped after the tick (a later tick's sample drained
        // early in real time) is ahead of t_n, not 584 years back.
        let ahead = TrackingSample::new(3_000_700_500, [0.0; 3], true);
        let s = estimator_sample(3_000_700_000, 3.0007, &ahead);
        assert!(
            (s.capture_time_s - 3.0007005).abs() < 1e-12,
            "{}",
            s.capture_time_s
        );
        // Real-time stamps (large monotonic values) keep their precision.
        let s_n = 987_654_321_000_000_000;
        let m = TrackingSample::new(s_n - 50_300_001, [0.0; 3], true);
        let s = estimator_sample(s_n, 12.0, &m);
        assert!((s.capture_time_s - (12.0 - 0.050300001)).abs() < 1e-12);
    }

    #[test]
    fn estimates_are_bounded_for_the_wire() {
        let b = Channel::HeartEstimate.bounds();
        // Before any measurement: infinite std and age.
        let e = wire_estimate(7, &Estimate::empty(0.0), &b).unwrap();
        assert_eq!(e.stamp.capture_ns, 7);
        assert_eq!(e.position_std_m, UNKNOWN_STD_M);
        assert_eq!(e.newest_measurement_age_ns, MAX_AGE_NS);
        assert_eq!(
            (e.converged(), e.tracking_stale()),
            (Some(false), Some(true))
        );
        let mut est = Estimate::empty(1.0);
        est.position_std_m = Vector3::new(1e-4, 3e-4, 2e-4);
        est.measurement_age_s = 0.0523;
        est.converged = true;
        est.tracking_stale = false;
        est.motion.position_m = Vector3::new(1e-3, 2e-3, 3e-3);
        let e = wire_estimate(7, &est, &b).unwrap();
        assert_eq!(e.position_std_m, 3e-4, "the largest axis");
        assert_eq!(e.newest_measurement_age_ns, 52_300_000);
        assert_eq!(e.x_m, [1e-3, 2e-3, 3e-3]);
        assert_eq!(
            (e.converged(), e.tracking_stale()),
            (Some(true), Some(false))
        );
        est.measurement_age_s = 1e6;
        assert_eq!(
            wire_estimate(7, &est, &b)
                .unwrap()
                .newest_measurement_age_ns,
            MAX_AGE_NS
        );
        // What the channel would refuse is not built.
        est.motion.velocity_m_s.x = f64::NAN;
        assert!(wire_estimate(7, &est, &b).is_none());
        assert!(unusable_estimate(7).check_content(&b).is_ok());
    }
}
