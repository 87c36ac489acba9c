//! Following the driver's servo tick, heartbeats, opening a session.

use anyhow::{Context, Result};
use beatforce_ipc::{
    Channel, Delivery, HEARTBEAT_PERIOD_NS, HeartbeatPublisher, JointState, ProcessKind,
    ProcessState, Session, SessionConfig, SignalHandling, Subscriber, SubscriberOptions,
    WaitOutcome, monotonic_now_ns,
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

/// What [`TickFollower::next`] saw.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Tick {
    /// The driver's joint state of a tick (its `step` and stamp are the
    /// tick's clock).
    State(JointState),
    /// The driver is gone (its publisher left): the session is over.
    Ended,
    /// SIGINT/SIGTERM.
    Stopped,
    /// Nothing within the timeout (the driver may not have started yet).
    Idle,
}

/// Follows the driver's servo tick (`d2m2/measured_js`), the clock of every
/// process downstream of the robot (tracker, estimator, console).
///
/// * Lockstep: every tick, in order (`step` 0, 1, 2, …), validated at its
///   own simulated instant `step · period_ns`; a skipped step is an error.
/// * Real time: the newest tick, validated at the monotonic clock; ticks
///   overtaken while this process was busy are skipped (counted in the
///   subscriber's `lost`).
pub struct TickFollower {
    sub: Subscriber<JointState>,
    lockstep: bool,
    period_ns: u64,
    next_step: u64,
    seen_driver: bool,
}

impl TickFollower {
    /// Subscribes to the tick of `session`. `period_ns` is the control
    /// period (lockstep stamps are `step · period_ns`).
    pub fn new(session: &Session, lockstep: bool, period_ns: u64) -> Result<Self> {
        let opts = if lockstep {
            // The driver waits for the controller, which waits for us: at
            // most a few ticks are ever pending; keep them all.
            SubscriberOptions::new().buffer_size(64)
        } else {
            SubscriberOptions::new()
        };
        Ok(Self {
            sub: session.subscriber::<JointState>(Channel::D2m2MeasuredJs, opts)?,
            lockstep,
            period_ns,
            next_step: 0,
            seen_driver: false,
        })
    }

    /// Whether the driver publishes the tick now.
    pub fn driver_connected(&self) -> bool {
        self.sub.publisher_count() > 0
    }

    /// The joint-state subscriber's counters.
    pub fn stats(&self) -> beatforce_ipc::ReceiveStats {
        self.sub.stats()
    }

    /// Waits up to `timeout` for the next tick; returns early on a signal
    /// (`stop`, checked at least every 50 ms).
    pub fn next(&mut self, stop: &AtomicBool, timeout: Duration) -> Result<Tick> {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(js) = self.take()? {
                self.seen_driver = true;
                return Ok(Tick::State(js));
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
                WaitOutcome::PublisherLeft if self.seen_driver => {
                    // Anything still queued was taken above; nothing is left.
                    if let Some(js) = self.take()? {
                        return Ok(Tick::State(js));
                    }
                    return Ok(Tick::Ended);
                }
                _ => {}
            }
        }
    }

    fn take(&mut self) -> Result<Option<JointState>> {
        if self.lockstep {
            let now_ns = self.next_step.saturating_mul(self.period_ns);
            match self.sub.try_receive(now_ns)? {
                Some(js) if js.step == self.next_step => {
                    self.next_step += 1;
                    Ok(Some(js))
                }
                Some(js) => anyhow::bail!(
                    "lockstep: tick {} arrived while tick {} was expected",
                    js.step,
                    self.next_step
                ),
                None => Ok(None),
            }
        } else {
            Ok(self.sub.receive_latest(monotonic_now_ns())?)
        }
    }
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
