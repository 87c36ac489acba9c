//! Following the driver's servo tick (or another per-tick message) and the
//! loop around it, heartbeats, opening a session.

use crate::Timeouts;
use anyhow::{Context, Result};
use beatforce_ipc::{
    Channel, Delivery, HEARTBEAT_PERIOD_NS, HeartbeatPublisher, JointState, Message, ProcessKind,
    ProcessState, Session, SessionConfig, SignalHandling, Subscriber, SubscriberOptions,
    TrackerStatus, WaitOutcome, monotonic_now_ns,
};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Opens the session `prefix` as node `node_name`, with the application
/// (ctrlc) handling signals. Every process of a `lockstep` session delivers
/// losslessly (`Delivery::Lossless`: publishers wait for a full subscriber
/// instead of overwriting, so the recorder misses nothing however fast
/// simulated time runs); real-time sessions keep the newest sample.
pub fn open_session(prefix: &str, node_name: &str, lockstep: bool) -> Result<Session> {
    Session::open(
        &SessionConfig::new(prefix)
            .node_name(node_name)
            .signal_handling(SignalHandling::Application)
            .delivery(if lockstep {
                Delivery::Lossless
            } else {
                Delivery::Latest
            }),
    )
    .with_context(|| format!("--prefix {prefix}"))
}

/// What [`StepFollower::next`] saw.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Tick<T = JointState> {
    /// The message of a tick (the driver's joint state: its `step` and stamp
    /// are the tick's clock).
    State(T),
    /// The peer is gone (its publisher left after its first message): the
    /// session is over.
    Ended,
    /// SIGINT/SIGTERM.
    Stopped,
    /// Nothing within the timeout (the peer may not have started yet).
    Idle,
}

/// A message that belongs to one driver tick (its `step`).
pub trait Stepped: Message {
    /// The driver tick it belongs to.
    fn step(&self) -> u64;
}

impl Stepped for JointState {
    fn step(&self) -> u64 {
        self.step
    }
}

impl Stepped for TrackerStatus {
    fn step(&self) -> u64 {
        self.step
    }
}

/// Follows one message per driver tick on a channel: the driver's servo
/// tick (`d2m2/measured_js`, [`TickFollower`]), the clock of every process
/// downstream of the robot (tracker, console), or the tracker's status
/// (`davinci/operating_state`, the estimator's clock).
///
/// * Lockstep: every tick, in order (`step` 0, 1, 2, …), validated at its
///   own simulated instant `step · period_ns`; a skipped step is an error.
/// * Real time: the newest tick, validated at the monotonic clock; ticks
///   overtaken while this process was busy are skipped (counted in the
///   subscriber's `lost`).
pub struct StepFollower<T: Stepped> {
    sub: Subscriber<T>,
    /// What a message is, in the lockstep error (`tick`, `tracker status of
    /// tick`).
    what: &'static str,
    lockstep: bool,
    period_ns: u64,
    next_step: u64,
    seen_peer: bool,
}

/// Follows the driver's servo tick (`d2m2/measured_js`).
pub type TickFollower = StepFollower<JointState>;

impl StepFollower<JointState> {
    /// Subscribes to the tick of `session`. `period_ns` is the control
    /// period (lockstep stamps are `step · period_ns`).
    pub fn new(session: &Session, lockstep: bool, period_ns: u64) -> Result<Self> {
        Self::on(
            session,
            Channel::D2m2MeasuredJs,
            "tick",
            lockstep,
            period_ns,
        )
    }
}

impl<T: Stepped> StepFollower<T> {
    /// Subscribes to `channel` of `session`; `what` names a message in
    /// errors. `period_ns` is the control period (lockstep stamps are
    /// `step · period_ns`).
    pub fn on(
        session: &Session,
        channel: Channel,
        what: &'static str,
        lockstep: bool,
        period_ns: u64,
    ) -> Result<Self> {
        let opts = if lockstep {
            // The driver waits for the controller, which waits for us: at
            // most a few ticks are ever pending; keep them all.
            SubscriberOptions::new().buffer_size(64)
        } else {
            SubscriberOptions::new()
        };
        Ok(Self {
            sub: session.subscriber::<T>(channel, opts)?,
            what,
            lockstep,
            period_ns,
            next_step: 0,
            seen_peer: false,
        })
    }

    /// Whether the peer publishes now.
    pub fn driver_connected(&self) -> bool {
        self.sub.publisher_count() > 0
    }

    /// The subscriber's counters.
    pub fn stats(&self) -> beatforce_ipc::ReceiveStats {
        self.sub.stats()
    }

    /// Waits up to `timeout` for the next tick; returns early on a signal
    /// (`stop`, checked at least every 50 ms).
    pub fn next(&mut self, stop: &AtomicBool, timeout: Duration) -> Result<Tick<T>> {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(m) = self.take()? {
                self.seen_peer = true;
                return Ok(Tick::State(m));
            }
            if stop.load(Ordering::SeqCst) {
                return Ok(Tick::Stopped);
            }
            let now = Instant::now();
            if now >= deadline {
                return Ok(Tick::Idle);
            }
            match self
                .sub
                .wait_until(deadline.min(now + Duration::from_millis(50)))?
            {
                WaitOutcome::PublisherLeft if self.seen_peer => {
                    // Anything still queued was taken above; nothing is left.
                    if let Some(m) = self.take()? {
                        return Ok(Tick::State(m));
                    }
                    return Ok(Tick::Ended);
                }
                _ => {}
            }
        }
    }

    fn take(&mut self) -> Result<Option<T>> {
        if self.lockstep {
            let now_ns = self.next_step.saturating_mul(self.period_ns);
            match self.sub.try_receive(now_ns)? {
                Some(m) if m.step() == self.next_step => {
                    self.next_step += 1;
                    Ok(Some(m))
                }
                Some(m) => anyhow::bail!(
                    "lockstep: {} {} arrived while tick {} was expected",
                    self.what,
                    m.step(),
                    self.next_step
                ),
                None => Ok(None),
            }
        } else {
            Ok(self.sub.receive_latest(monotonic_now_ns())?)
        }
    }
}

/// How [`follow`] ended (without an error).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Followed {
    /// Ticks handled.
    pub ticks: u64,
    /// Whether SIGINT/SIGTERM ended it (rather than the peer leaving).
    pub interrupted: bool,
}

/// The loop of a process that does one thing per message of `follower`
/// (`on(message, ticks handled before it)`), beating `Running` all along (in
/// waits of at most 100 ms) and its goodbye at the end. It ends when the
/// peer leaves or on a signal (`stop`); no message within
/// `timeouts.startup_timeout_s` (before the first) or
/// `timeouts.tick_timeout_s` (after one) is an error that names `what`
/// (`driver tick`, …) and, at start-up, the session `prefix`.
pub fn follow<T: Stepped>(
    follower: &mut StepFollower<T>,
    beat: &mut Beat,
    stop: &AtomicBool,
    timeouts: &Timeouts,
    what: &str,
    prefix: &str,
    mut on: impl FnMut(T, u64) -> Result<()>,
) -> Result<Followed> {
    let tick_timeout = Duration::from_secs_f64(timeouts.tick_timeout_s);
    let mut done = Followed::default();
    let mut deadline = Instant::now() + Duration::from_secs_f64(timeouts.startup_timeout_s);
    let result = (|| -> Result<()> {
        loop {
            beat.tick(ProcessState::Running)?;
            // Slices of ≤ 100 ms, so the heartbeat goes on while idle.
            let slice = deadline
                .saturating_duration_since(Instant::now())
                .min(Duration::from_millis(100));
            let m = match follower.next(stop, slice)? {
                Tick::State(m) => m,
                Tick::Ended => return Ok(()),
                Tick::Stopped => {
                    done.interrupted = true;
                    return Ok(());
                }
                Tick::Idle if Instant::now() < deadline => continue,
                Tick::Idle if done.ticks == 0 => anyhow::bail!(
                    "no {what} on session `{prefix}` within {} s (startup_timeout_s)",
                    timeouts.startup_timeout_s
                ),
                Tick::Idle => anyhow::bail!(
                    "no {what} within {} s after {} ticks (tick_timeout_s)",
                    timeouts.tick_timeout_s,
                    done.ticks
                ),
            };
            on(m, done.ticks)?;
            done.ticks += 1;
            deadline = Instant::now() + tick_timeout;
        }
    })();
    beat.goodbye();
    result.map(|()| done)
}

/// A process's heartbeat at [`HEARTBEAT_PERIOD_NS`]: call [`Beat::tick`]
/// from the loop (it sends only when a period has passed) and
/// [`Beat::goodbye`] once on the way out.
pub struct Beat {
    publisher: HeartbeatPublisher,
    next_ns: u64,
}

impl Beat {
    /// The heartbeat of process `kind`; the first beat (`Starting`) goes out
    /// at once.
    pub fn new(session: &Session, kind: ProcessKind) -> Result<Self> {
        let mut b = Self {
            publisher: session.heartbeat_publisher(kind)?,
            next_ns: 0,
        };
        b.tick(ProcessState::Starting)?;
        Ok(b)
    }

    /// Beats with `state` if a period has passed since the last beat.
    pub fn tick(&mut self, state: ProcessState) -> Result<()> {
        let now = monotonic_now_ns();
        if now >= self.next_ns {
            self.publisher.beat(now, state)?;
            self.next_ns = now + HEARTBEAT_PERIOD_NS;
        }
        Ok(())
    }

    /// Beats with `state` now (a state change: `Running` once every port
    /// exists, `Degraded` on a fault).
    pub fn now(&mut self, state: ProcessState) -> Result<()> {
        let now = monotonic_now_ns();
        self.publisher.beat(now, state)?;
        self.next_ns = now + HEARTBEAT_PERIOD_NS;
        Ok(())
    }

    /// The last beat (`Stopping`): monitors see a clean exit at once.
    pub fn goodbye(&mut self) {
        let _ = self
            .publisher
            .beat(monotonic_now_ns(), ProcessState::Stopping);
    }

    /// Heartbeats sent (for the process report).
    pub fn sent(&self) -> u64 {
        self.publisher.sent()
    }

    /// The heartbeat channel.
    pub fn channel(&self) -> Channel {
        Channel::Heartbeat(self.publisher.kind())
    }
}

/// The wire capture time of something that happened at science time
/// `at_s`, published on the tick of science time `t_n` stamped `s_n`:
/// `s_n − round((t_n − at_s)·1e9)`, saturated to the `u64` range (only an
/// instant before the clock's origin could leave it; a NaN lag counts as 0).
/// The inverse is [`science_time_s`]; the round trip is exact to 1 ns.
pub fn wire_time_ns(s_n: u64, t_n: f64, at_s: f64) -> u64 {
    let lag_ns = ((t_n - at_s) * 1e9).round();
    // `as` from f64 saturates (and maps NaN to 0): no overflow possible.
    let ns = i128::from(s_n) - lag_ns as i128;
    ns.clamp(0, i128::from(u64::MAX)) as u64
}

/// The science time of the wire capture time `capture_ns`, seen on the tick
/// of science time `t_n` stamped `s_n`: `t_n − (s_n − capture_ns)·1e-9`
/// (the difference taken in i128: signed and exact, so a capture stamped
/// after `s_n` lies ahead of `t_n`, and large monotonic stamps keep their
/// precision).
pub fn science_time_s(s_n: u64, t_n: f64, capture_ns: u64) -> f64 {
    t_n - (i128::from(s_n) - i128::from(capture_ns)) as f64 * 1e-9
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wire_and_science_times_round_trip_within_a_nanosecond() {
        let mut worst = 0.0f64;
        // 25 and 30 Hz frames delivered 0, 50 and 200 ms late, on ticks
        // over 100 s, and far out (a day of simulated time).
        for n in (0..143_000usize).step_by(7).chain([123_456_789]) {
            let t_n = n as f64 * 0.0007;
            let s_n = n as u64 * 700_000;
            for (rate_hz, latency_s) in [(25.0, 0.05), (30.0, 0.0), (30.0, 0.2)] {
                let k = ((t_n - latency_s) * rate_hz).floor();
                if k < 0.0 {
                    continue;
                }
                let at_s = k / rate_hz;
                let back = science_time_s(s_n, t_n, wire_time_ns(s_n, t_n, at_s));
                worst = worst.max((back - at_s).abs());
            }
        }
        assert!(worst <= 1e-9, "worst round trip {worst} s");
        // Real time: the same lag from a large monotonic stamp.
        let s_n = 987_654_321_000_123u64;
        let c = wire_time_ns(s_n, 3.0007, 2.9504);
        assert_eq!(s_n - c, 50_300_000);
        assert!((science_time_s(s_n, 3.0007, c) - 2.9504).abs() <= 1e-9);
        // Signed: a capture stamped after the tick lies ahead of it.
        assert!((science_time_s(3_000_700_000, 3.0007, 3_000_700_500) - 3.0007005).abs() < 1e-12);
    }

    #[test]
    fn wire_times_saturate_instead_of_wrapping() {
        assert_eq!(
            wire_time_ns(1_000, 0.0, -1.0),
            0,
            "before the clock's origin"
        );
        assert_eq!(wire_time_ns(1_000, 1e-6, f64::NAN), 1_000);
        assert_eq!(
            wire_time_ns(u64::MAX, 0.0, 1.0),
            u64::MAX,
            "a capture ahead"
        );
    }
}
