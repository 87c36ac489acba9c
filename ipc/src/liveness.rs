//! Liveness: heartbeats plus iceoryx2's node monitoring, surfaced as an
//! explicit [`Liveness`] state — never as silence.
//!
//! Each process publishes a [`Heartbeat`] on `<process>/heartbeat` every
//! ~100 ms ([`HeartbeatPublisher`]). A [`HeartbeatMonitor`] turns what it
//! receives into a state at the caller's `now_ns`:
//!
//! * `Alive` — a heartbeat captured within `deadline_ns`;
//! * `Stale { since_ns }` — none for longer (or none yet); `since_ns` is the
//!   capture time of the last heartbeat (or the monitor's start). A hung
//!   process is stale: its node is still alive.
//! * `Dead` — the process said goodbye (`ProcessState::Stopping`), or a
//!   node scan ([`crate::Session::scan_nodes`]) finds its node dead
//!   (crashed) or gone. Clean the dead node's resources with
//!   [`crate::Session::cleanup_dead_nodes`].
//!
//! A new heartbeat from a new pid (a restarted process) makes it `Alive`
//! again.

use crate::bounds::ReceiveStats;
use crate::error::{ReceiveError, SendError};
use crate::messages::{Heartbeat, ProcessKind, ProcessState};
use crate::port::{Publisher, SendReport, Subscriber};
use crate::session::NodeScan;

/// Default heartbeat period, ns.
pub const HEARTBEAT_PERIOD_NS: u64 = 100_000_000;
/// Default liveness deadline: five missed heartbeats, ns.
pub const LIVENESS_DEADLINE_NS: u64 = 500_000_000;

/// The state of a peer process.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Liveness {
    /// Heartbeats arrive within the deadline.
    Alive,
    /// No heartbeat within the deadline since `since_ns` (last heartbeat's
    /// capture time, or when monitoring started if none came yet).
    Stale {
        /// Monotonic time of the last sign of life, ns.
        since_ns: u64,
    },
    /// The process stopped, crashed, or is gone.
    Dead,
}

/// The pure liveness state machine of one peer (no I/O, no clock).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LivenessTracker {
    deadline_ns: u64,
    started_ns: u64,
    last_seen_ns: Option<u64>,
    pid: Option<u32>,
    stopped: bool,
    node_dead: bool,
    reported: Option<ProcessState>,
}

impl LivenessTracker {
    /// Tracking starts at `now_ns` with nothing seen.
    pub fn new(deadline_ns: u64, now_ns: u64) -> Self {
        Self {
            deadline_ns,
            started_ns: now_ns,
            last_seen_ns: None,
            pid: None,
            stopped: false,
            node_dead: false,
            reported: None,
        }
    }

    /// Takes in a (validated) heartbeat.
    pub fn observe(&mut self, hb: &Heartbeat) {
        if self.pid != Some(hb.pid) {
            self.node_dead = false;
        }
        self.pid = Some(hb.pid);
        self.last_seen_ns = Some(
            self.last_seen_ns
                .map_or(hb.stamp.capture_ns, |t| t.max(hb.stamp.capture_ns)),
        );
        self.stopped = hb.state() == Some(ProcessState::Stopping);
        self.reported = hb.state();
    }

    /// The life-cycle state the last heartbeat reported (`None`: none yet,
    /// or an unknown state value).
    pub fn reported_state(&self) -> Option<ProcessState> {
        self.reported
    }

    /// Takes in a node scan: the peer's node dead or gone means the process is.
    pub fn apply_scan(&mut self, scan: &NodeScan) {
        if let Some(pid) = self.pid
            && !scan.is_alive(pid)
        {
            self.node_dead = true;
        }
    }

    /// The pid of the last heartbeat.
    pub fn pid(&self) -> Option<u32> {
        self.pid
    }

    /// The state at `now_ns`.
    pub fn state(&self, now_ns: u64) -> Liveness {
        if self.stopped || self.node_dead {
            return Liveness::Dead;
        }
        match self.last_seen_ns {
            Some(t) if now_ns.saturating_sub(t) <= self.deadline_ns => Liveness::Alive,
            Some(t) => Liveness::Stale { since_ns: t },
            None => Liveness::Stale {
                since_ns: self.started_ns,
            },
        }
    }
}

/// Publishes this process's heartbeat.
#[derive(Debug)]
pub struct HeartbeatPublisher {
    kind: ProcessKind,
    pid: u32,
    publisher: Publisher<Heartbeat>,
}

impl HeartbeatPublisher {
    pub(crate) fn new(kind: ProcessKind, publisher: Publisher<Heartbeat>) -> Self {
        Self {
            kind,
            pid: std::process::id(),
            publisher,
        }
    }

    /// Sends one heartbeat captured at `now_ns`.
    pub fn beat(&mut self, now_ns: u64, state: ProcessState) -> Result<SendReport, SendError> {
        self.publisher
            .send(&Heartbeat::new(now_ns, self.kind, self.pid, state))
    }

    /// The process kind.
    pub fn kind(&self) -> ProcessKind {
        self.kind
    }

    /// Heartbeats sent so far.
    pub fn sent(&self) -> u64 {
        self.publisher.sent()
    }
}

/// Watches one peer process's heartbeats.
#[derive(Debug)]
pub struct HeartbeatMonitor {
    kind: ProcessKind,
    subscriber: Subscriber<Heartbeat>,
    tracker: LivenessTracker,
    wrong_kind: u64,
}

impl HeartbeatMonitor {
    pub(crate) fn new(
        kind: ProcessKind,
        subscriber: Subscriber<Heartbeat>,
        tracker: LivenessTracker,
    ) -> Self {
        Self {
            kind,
            subscriber,
            tracker,
            wrong_kind: 0,
        }
    }

    /// Takes in every waiting heartbeat and returns the state at `now_ns`.
    pub fn poll(&mut self, now_ns: u64) -> Result<Liveness, ReceiveError> {
        while let Some(hb) = self.subscriber.try_receive(now_ns)? {
            if hb.kind() == Some(self.kind) {
                self.tracker.observe(&hb);
            } else {
                self.wrong_kind = self.wrong_kind.saturating_add(1);
            }
        }
        Ok(self.tracker.state(now_ns))
    }

    /// Takes in a node scan (see [`LivenessTracker::apply_scan`]).
    pub fn apply_scan(&mut self, scan: &NodeScan) {
        self.tracker.apply_scan(scan);
    }

    /// The state at `now_ns` without receiving.
    pub fn state(&self, now_ns: u64) -> Liveness {
        self.tracker.state(now_ns)
    }

    /// The peer's pid, once a heartbeat arrived.
    pub fn pid(&self) -> Option<u32> {
        self.tracker.pid()
    }

    /// The state the peer's last heartbeat reported (e.g. the driver's
    /// `Degraded` while it holds or has disabled the robot).
    pub fn reported_state(&self) -> Option<ProcessState> {
        self.tracker.reported_state()
    }

    /// The heartbeat subscriber's counters.
    pub fn stats(&self) -> ReceiveStats {
        self.subscriber.stats()
    }

    /// Heartbeats on this channel that named another process kind (ignored).
    pub fn wrong_kind(&self) -> u64 {
        self.wrong_kind
    }

    /// The watched process kind.
    pub fn kind(&self) -> ProcessKind {
        self.kind
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::session::{NodeInfo, NodeStatus};

    fn hb(t: u64, pid: u32, state: ProcessState) -> Heartbeat {
        Heartbeat::new(t, ProcessKind::Console, pid, state)
    }

    #[test]
    fn stale_until_seen_then_alive_then_stale() {
        let mut t = LivenessTracker::new(100, 1_000);
        assert_eq!(t.state(1_000), Liveness::Stale { since_ns: 1_000 });
        t.observe(&hb(1_050, 7, ProcessState::Running));
        assert_eq!(t.state(1_150), Liveness::Alive);
        assert_eq!(t.state(1_151), Liveness::Stale { since_ns: 1_050 });
    }

    #[test]
    fn stopping_and_dead_nodes_are_dead_and_a_restart_revives() {
        let mut t = LivenessTracker::new(100, 0);
        t.observe(&hb(10, 7, ProcessState::Stopping));
        assert_eq!(t.state(10), Liveness::Dead);
        t.observe(&hb(20, 7, ProcessState::Running));
        assert_eq!(t.state(20), Liveness::Alive);
        let scan = NodeScan {
            nodes: vec![NodeInfo {
                pid: Some(7),
                name: None,
                status: NodeStatus::Dead,
            }],
        };
        t.apply_scan(&scan);
        assert_eq!(t.state(20), Liveness::Dead);
        t.observe(&hb(30, 8, ProcessState::Starting));
        assert_eq!(t.state(30), Liveness::Alive, "new pid: restarted");
        t.apply_scan(&NodeScan::default());
        assert_eq!(t.state(30), Liveness::Dead, "its node is gone");
    }

    #[test]
    fn the_reported_state_is_the_last_heartbeats() {
        let mut t = LivenessTracker::new(100, 0);
        assert_eq!(t.reported_state(), None);
        t.observe(&hb(10, 7, ProcessState::Running));
        assert_eq!(t.reported_state(), Some(ProcessState::Running));
        t.observe(&hb(20, 7, ProcessState::Degraded));
        assert_eq!(t.reported_state(), Some(ProcessState::Degraded));
        assert_eq!(t.state(20), Liveness::Alive, "degraded is still alive");
    }
}
