//! A session: one iceoryx2 node in its own isolated instance (prefix).

use core::time::Duration;
use std::path::PathBuf;

use iceoryx2::config::Config;
use iceoryx2::node::{Node, NodeState, NodeView, NodeWaitFailure};
use iceoryx2::prelude::{
    CallbackProgression, EventId, FileName, NodeBuilder, NodeName, Path, SemanticString,
    ServiceName, SignalHandlingMode,
};
use iceoryx2::service::port_factory::{
    event as event_factory, publish_subscribe as pubsub_factory,
};

use crate::bounds::Bounds;
use crate::channel::Channel;
use crate::error::{CleanupError, CreateError, ListError, SessionError};
use crate::liveness::{HeartbeatMonitor, HeartbeatPublisher, LivenessTracker};
use crate::messages::{Message, ProcessKind};
use crate::port::{Publisher, Subscriber};
use crate::service::SessionService;

/// Event id of "a sample was sent".
pub(crate) const EVENT_SAMPLE: usize = 0;
/// Event id iceoryx2 emits when a publisher's notifier is dropped.
pub(crate) const EVENT_PUBLISHER_LEFT: usize = 1;
/// Event id iceoryx2 emits when a dead publisher's notifier is cleaned up.
pub(crate) const EVENT_PUBLISHER_DIED: usize = 2;
const EVENT_ID_MAX: usize = 3;

/// Longest session prefix: the iceoryx2 prefix `bf-<prefix>-` goes into
/// Unix socket paths (`/tmp/iceoryx2/bf-<prefix>-<39 digits>.event`), which
/// must stay under 108 bytes.
pub const MAX_PREFIX_LEN: usize = 24;
/// Longest root path.
pub const MAX_ROOT_PATH_LEN: usize = 48;

/// Who handles SIGINT/SIGTERM.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SignalHandling {
    /// The application (default): iceoryx2 installs no signal handler
    /// (`SignalHandlingMode::Disabled`) and [`Session::termination_requested`]
    /// is always false.
    #[default]
    Application,
    /// iceoryx2 captures SIGINT, SIGTERM and the other non-fatal signals
    /// (`SignalHandlingMode::HandleTerminationRequests`); poll
    /// [`Session::termination_requested`]. The handlers are installed on the
    /// first poll and replace the application's.
    Iceoryx2,
}

/// Settings of a [`Session`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SessionConfig {
    /// Isolates this instance: only sessions with the same prefix see each
    /// other. 1 to [`MAX_PREFIX_LEN`] bytes of `[a-z0-9_]`.
    pub prefix: String,
    /// Directory for iceoryx2's node/service files and event sockets
    /// (default `/tmp/iceoryx2/`). Shared memory is always under `/dev/shm`,
    /// isolated by the prefix alone.
    pub root_path: Option<PathBuf>,
    /// Node name shown by iceoryx2 tools (need not be unique), e.g. the process name.
    pub node_name: String,
    /// Who handles termination signals.
    pub signal_handling: SignalHandling,
    /// Delivery when a subscriber's buffer is full (every process of a
    /// session must agree: iceoryx2 refuses to open a service otherwise).
    pub delivery: Delivery,
}

/// What a publisher does when a subscriber's buffer is full.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Delivery {
    /// Real time (default): the oldest sample is overwritten (safe
    /// overflow) and the loss shows as a sequence gap; a publisher never
    /// waits, so a slow recorder cannot stall the control loop.
    #[default]
    Latest,
    /// Lockstep: no sample is ever dropped; a publisher waits until every
    /// subscriber has room (iceoryx2 `RetryUntilDelivered`). Simulated time
    /// then advances no faster than the slowest subscriber (the recorder)
    /// drains. Every subscriber must drain what it subscribes to.
    Lossless,
}

impl SessionConfig {
    /// A session named `prefix`, default root, application signal handling.
    pub fn new(prefix: impl Into<String>) -> Self {
        Self {
            prefix: prefix.into(),
            root_path: None,
            node_name: String::new(),
            signal_handling: SignalHandling::Application,
            delivery: Delivery::Latest,
        }
    }

    /// Sets the delivery policy.
    pub fn delivery(mut self, value: Delivery) -> Self {
        self.delivery = value;
        self
    }

    /// Sets the node name.
    pub fn node_name(mut self, name: impl Into<String>) -> Self {
        self.node_name = name.into();
        self
    }

    /// Sets the root path.
    pub fn root_path(mut self, path: impl Into<PathBuf>) -> Self {
        self.root_path = Some(path.into());
        self
    }

    /// Sets who handles signals.
    pub fn signal_handling(mut self, value: SignalHandling) -> Self {
        self.signal_handling = value;
        self
    }
}

/// `Ok` if `prefix` is a valid session prefix.
pub fn validate_prefix(prefix: &str) -> Result<(), SessionError> {
    let bad = |reason| {
        Err(SessionError::InvalidPrefix {
            prefix: prefix.to_owned(),
            reason,
        })
    };
    if prefix.is_empty() {
        return bad("empty");
    }
    if prefix.len() > MAX_PREFIX_LEN {
        return bad("longer than 24 bytes");
    }
    if !prefix
        .bytes()
        .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'_')
    {
        return bad("only a-z, 0-9 and _ are allowed");
    }
    Ok(())
}

/// The iceoryx2 file prefix of a session prefix. The `-` separators cannot
/// occur in a session prefix, so no prefix is a prefix of another's files.
pub fn iceoryx2_prefix(prefix: &str) -> String {
    format!("bf-{prefix}-")
}

/// Options of a subscriber.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SubscriberOptions {
    /// Buffer size in samples; `None`: the channel's default.
    pub buffer_size: Option<usize>,
    /// Validation bounds; `None`: the channel's.
    pub bounds: Option<Bounds>,
}

impl SubscriberOptions {
    /// The channel's defaults.
    pub fn new() -> Self {
        Self::default()
    }

    /// A recorder: the largest buffer the channel offers, so that every
    /// sample is kept between wake-ups (losses show in `ReceiveStats::lost`),
    /// and no deadline: a recorder keeps late samples (and lockstep sessions
    /// stamp simulated time, which is "old" on the monotonic clock). Content
    /// and sequence are still checked.
    pub fn recorder(channel: Channel) -> Self {
        let mut bounds = channel.bounds().with_max_age_ns(u64::MAX);
        bounds.max_future_ns = u64::MAX;
        Self {
            buffer_size: Some(channel.settings().subscriber_max_buffer_size),
            bounds: Some(bounds),
        }
    }

    /// Sets the buffer size.
    pub fn buffer_size(mut self, n: usize) -> Self {
        self.buffer_size = Some(n);
        self
    }

    /// Sets the bounds.
    pub fn bounds(mut self, b: Bounds) -> Self {
        self.bounds = Some(b);
        self
    }
}

/// Liveness of an iceoryx2 node as its monitor reports it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NodeStatus {
    /// Its process holds its monitor lock.
    Alive,
    /// Its process died without cleaning up; its resources are stale.
    Dead,
    /// This process may not inspect it (another user).
    Inaccessible,
    /// Its files are inconsistent.
    Undefined,
}

/// One node of the session.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NodeInfo {
    /// The owner process, when readable.
    pub pid: Option<u32>,
    /// The node name, when readable.
    pub name: Option<String>,
    /// Its status.
    pub status: NodeStatus,
}

/// Every node of a session at one instant.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct NodeScan {
    /// The nodes.
    pub nodes: Vec<NodeInfo>,
}

impl NodeScan {
    /// Whether a node of process `pid` is alive.
    pub fn is_alive(&self, pid: u32) -> bool {
        self.nodes
            .iter()
            .any(|n| n.pid == Some(pid) && n.status == NodeStatus::Alive)
    }

    /// Whether a node of process `pid` is dead (crashed, not yet cleaned).
    pub fn is_dead(&self, pid: u32) -> bool {
        self.nodes
            .iter()
            .any(|n| n.pid == Some(pid) && n.status == NodeStatus::Dead)
    }

    /// Whether any node belongs to process `pid`.
    pub fn has_pid(&self, pid: u32) -> bool {
        self.nodes.iter().any(|n| n.pid == Some(pid))
    }

    /// Number of dead nodes.
    pub fn dead_count(&self) -> usize {
        self.nodes
            .iter()
            .filter(|n| n.status == NodeStatus::Dead)
            .count()
    }
}

/// Result of [`Session::cleanup_dead_nodes`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CleanupReport {
    /// Dead nodes whose resources this call removed (or found removed).
    pub cleaned: usize,
    /// Dead nodes that could not be cleaned (permissions, another cleaner).
    pub failed: usize,
}

/// A connection to one isolated beatforce instance: an iceoryx2 node whose
/// every file and shared-memory segment carries the prefix `bf-<prefix>-`.
///
/// The ports it creates are not `Send` (iceoryx2's single-threaded `ipc`
/// service): a thread that communicates opens its own session. The ports
/// keep what they need alive; they may outlive the `Session`.
#[derive(Debug)]
pub struct Session {
    node: Node<SessionService>,
    config: Config,
    prefix: String,
    signal_handling: SignalHandling,
    delivery: Delivery,
}

impl Session {
    /// Opens a session. Built from `Config::default()`, not from any
    /// `iceoryx2.toml` on the machine, so every process of a session agrees.
    /// Dead nodes of the session are cleaned up on the way (iceoryx2 does so
    /// whenever a node is created or dropped).
    pub fn open(cfg: &SessionConfig) -> Result<Self, SessionError> {
        validate_prefix(&cfg.prefix)?;
        let mut config = Config::default();
        let iox_prefix = iceoryx2_prefix(&cfg.prefix);
        config.global.prefix =
            FileName::new(iox_prefix.as_bytes()).map_err(|_| SessionError::InvalidPrefix {
                prefix: cfg.prefix.clone(),
                reason: "not a valid file name",
            })?;
        if let Some(root) = &cfg.root_path {
            let shown = root.display().to_string();
            let bad = |reason| SessionError::InvalidRootPath {
                path: shown.clone(),
                reason,
            };
            let s = root.to_str().ok_or_else(|| bad("not UTF-8"))?;
            if !root.is_absolute() {
                return Err(bad("not absolute"));
            }
            if s.len() > MAX_ROOT_PATH_LEN {
                return Err(bad("longer than 48 bytes"));
            }
            let mut s = s.to_owned();
            if !s.ends_with('/') {
                s.push('/');
            }
            let path = Path::new(s.as_bytes()).map_err(|_| bad("not a valid path"))?;
            config.global.set_root_path(&path);
        }
        let name = NodeName::new(&cfg.node_name).map_err(|_| SessionError::InvalidNodeName {
            name: cfg.node_name.clone(),
        })?;
        let mode = match cfg.signal_handling {
            SignalHandling::Application => SignalHandlingMode::Disabled,
            SignalHandling::Iceoryx2 => SignalHandlingMode::HandleTerminationRequests,
        };
        let node = NodeBuilder::new()
            .config(&config)
            .name(&name)
            .signal_handling_mode(mode)
            .create::<SessionService>()
            .map_err(|e| SessionError::Node {
                detail: format!("{e:?}"),
            })?;
        Ok(Self {
            node,
            config,
            prefix: cfg.prefix.clone(),
            signal_handling: cfg.signal_handling,
            delivery: cfg.delivery,
        })
    }

    /// The session prefix.
    pub fn prefix(&self) -> &str {
        &self.prefix
    }

    /// With [`SignalHandling::Iceoryx2`]: whether SIGINT or SIGTERM arrived
    /// since the last call. Always false with [`SignalHandling::Application`].
    pub fn termination_requested(&self) -> bool {
        match self.signal_handling {
            SignalHandling::Application => false,
            SignalHandling::Iceoryx2 => {
                matches!(
                    self.node.wait(Duration::ZERO),
                    Err(NodeWaitFailure::TerminationRequest)
                )
            }
        }
    }

    /// A publisher of `T` on `channel`.
    pub fn publisher<T: Message>(&self, channel: Channel) -> Result<Publisher<T>, CreateError> {
        check_payload::<T>(channel)?;
        let pubsub = self.pubsub::<T>(channel)?;
        let event = self.event(channel)?;
        Publisher::create(channel, pubsub, event, self.delivery)
    }

    /// A subscriber of `T` on `channel`.
    pub fn subscriber<T: Message>(
        &self,
        channel: Channel,
        options: SubscriberOptions,
    ) -> Result<Subscriber<T>, CreateError> {
        check_payload::<T>(channel)?;
        let settings = channel.settings();
        let buffer = options.buffer_size.unwrap_or(settings.default_buffer_size);
        if buffer == 0 || buffer > settings.subscriber_max_buffer_size {
            return Err(CreateError::BufferSize {
                channel,
                requested: buffer,
                max: settings.subscriber_max_buffer_size,
            });
        }
        let bounds = options.bounds.unwrap_or_else(|| channel.bounds());
        bounds
            .validate()
            .map_err(|field| CreateError::InvalidBounds { channel, field })?;
        let pubsub = self.pubsub::<T>(channel)?;
        let event = self.event(channel)?;
        Subscriber::create(channel, pubsub, event, buffer, bounds)
    }

    /// This process's heartbeat publisher, on `<kind>/heartbeat`.
    pub fn heartbeat_publisher(
        &self,
        kind: ProcessKind,
    ) -> Result<HeartbeatPublisher, CreateError> {
        Ok(HeartbeatPublisher::new(
            kind,
            self.publisher(Channel::Heartbeat(kind))?,
        ))
    }

    /// A monitor of process `kind`'s heartbeats, starting at `now_ns`, that
    /// reports it stale after `deadline_ns` without one
    /// ([`crate::LIVENESS_DEADLINE_NS`] is the default).
    pub fn heartbeat_monitor(
        &self,
        kind: ProcessKind,
        deadline_ns: u64,
        now_ns: u64,
    ) -> Result<HeartbeatMonitor, CreateError> {
        let channel = Channel::Heartbeat(kind);
        let subscriber = self.subscriber(channel, SubscriberOptions::new())?;
        Ok(HeartbeatMonitor::new(
            kind,
            subscriber,
            LivenessTracker::new(deadline_ns, now_ns),
        ))
    }

    fn service_name(channel: Channel, pattern: &'static str) -> Result<ServiceName, CreateError> {
        ServiceName::new(channel.name()).map_err(|e| CreateError::Service {
            channel,
            pattern,
            detail: format!("{e:?}"),
        })
    }

    fn pubsub<T: Message>(
        &self,
        channel: Channel,
    ) -> Result<pubsub_factory::PortFactory<SessionService, T, ()>, CreateError> {
        let s = channel.settings();
        let name = Self::service_name(channel, "publish-subscribe")?;
        self.node
            .service_builder(&name)
            .publish_subscribe::<T>()
            .enable_safe_overflow(s.safe_overflow && self.delivery == Delivery::Latest)
            .history_size(s.history_size)
            .subscriber_max_buffer_size(s.subscriber_max_buffer_size)
            .subscriber_max_borrowed_samples(s.subscriber_max_borrowed_samples)
            .max_publishers(s.max_publishers)
            .max_subscribers(s.max_subscribers)
            .max_nodes(s.max_nodes)
            .open_or_create()
            .map_err(|e| CreateError::Service {
                channel,
                pattern: "publish-subscribe",
                detail: format!("{e:?}"),
            })
    }

    fn event(
        &self,
        channel: Channel,
    ) -> Result<event_factory::PortFactory<SessionService>, CreateError> {
        let s = channel.settings();
        let name = Self::service_name(channel, "event")?;
        self.node
            .service_builder(&name)
            .event()
            .max_notifiers(s.max_publishers)
            .max_listeners(s.max_subscribers)
            .max_nodes(s.max_nodes)
            .event_id_max_value(EVENT_ID_MAX)
            .notifier_dropped_event(EventId::new(EVENT_PUBLISHER_LEFT))
            .notifier_dead_event(EventId::new(EVENT_PUBLISHER_DIED))
            .open_or_create()
            .map_err(|e| CreateError::Service {
                channel,
                pattern: "event",
                detail: format!("{e:?}"),
            })
    }

    /// Every node of this session (this one included), alive or dead.
    pub fn scan_nodes(&self) -> Result<NodeScan, ListError> {
        let mut scan = NodeScan::default();
        Node::<SessionService>::list(&self.config, |state| {
            let (status, details) = match &state {
                NodeState::Alive(v) => (NodeStatus::Alive, v.details().clone()),
                NodeState::Dead(v) => (NodeStatus::Dead, v.details().clone()),
                NodeState::Inaccessible(_) => (NodeStatus::Inaccessible, None),
                NodeState::Undefined(_) => (NodeStatus::Undefined, None),
            };
            scan.nodes.push(NodeInfo {
                pid: details
                    .as_ref()
                    .and_then(|d| u32::try_from(d.process_id().value()).ok()),
                name: details.as_ref().map(|d| d.name().as_str().to_owned()),
                status,
            });
            CallbackProgression::Continue
        })
        .map_err(|e| ListError::List {
            detail: format!("{e:?}"),
        })?;
        Ok(scan)
    }

    /// Removes the stale resources (shared memory, sockets, port and service
    /// registrations) of every dead node of this session. Waits up to 500 ms
    /// per node for another process that is cleaning it already.
    pub fn cleanup_dead_nodes(&self) -> Result<CleanupReport, CleanupError> {
        let mut report = CleanupReport::default();
        Node::<SessionService>::list(&self.config, |state| {
            if let NodeState::Dead(view) = state {
                match view.blocking_remove_stale_resources(Duration::from_millis(500)) {
                    Ok(()) => report.cleaned += 1,
                    Err(_) => report.failed += 1,
                }
            }
            CallbackProgression::Continue
        })
        .map_err(|e| CleanupError::List {
            detail: format!("{e:?}"),
        })?;
        Ok(report)
    }
}

/// The files a session prefix has left behind: `/dev/shm` segments and
/// entries under `root_path` (default `/tmp/iceoryx2/`) whose names start
/// with the prefix's iceoryx2 prefix. Call it once every process of the
/// session has exited; with processes alive it lists their live resources.
pub fn session_files(prefix: &str, root_path: Option<&std::path::Path>) -> Vec<PathBuf> {
    let start = iceoryx2_prefix(prefix);
    let root = root_path.map_or_else(|| PathBuf::from("/tmp/iceoryx2"), PathBuf::from);
    let mut found = Vec::new();
    let mut dirs = vec![PathBuf::from("/dev/shm"), root];
    while let Some(dir) = dirs.pop() {
        let Ok(entries) = std::fs::read_dir(&dir) else {
            continue;
        };
        for e in entries.flatten() {
            let path = e.path();
            if e.file_name().to_string_lossy().starts_with(&start) {
                found.push(path);
            } else if dir != std::path::Path::new("/dev/shm")
                && e.file_type().is_ok_and(|t| t.is_dir())
            {
                dirs.push(path);
            }
        }
    }
    found.sort();
    found
}

/// The files of a session prefix that group or others may read, write or
/// execute (any of the mode bits `0o077`), with their modes; symbolic links
/// under the prefix's names are listed too (the session never makes one).
pub fn exposed_session_files(
    prefix: &str,
    root_path: Option<&std::path::Path>,
) -> Vec<(PathBuf, u32)> {
    use std::os::unix::fs::PermissionsExt;
    session_files(prefix, root_path)
        .into_iter()
        .filter_map(|p| {
            let m = std::fs::symlink_metadata(&p).ok()?;
            let mode = m.permissions().mode() & 0o7777;
            (m.file_type().is_symlink() || mode & 0o077 != 0).then_some((p, mode))
        })
        .collect()
}

/// Removes what [`session_files`] lists (what killed processes left) and
/// returns the files it could not remove. Only for a prefix whose processes have all
/// exited: it would pull shared memory from under live ones.
pub fn remove_session_files(prefix: &str, root_path: Option<&std::path::Path>) -> Vec<PathBuf> {
    session_files(prefix, root_path)
        .into_iter()
        .filter(|p| {
            let r = if p.is_dir() {
                std::fs::remove_dir_all(p)
            } else {
                std::fs::remove_file(p)
            };
            r.is_err() && p.exists()
        })
        .collect()
}

fn check_payload<T: Message>(channel: Channel) -> Result<(), CreateError> {
    if channel.payload_type_name() == T::TYPE_NAME {
        Ok(())
    } else {
        Err(CreateError::PayloadMismatch {
            channel,
            expected: channel.payload_type_name(),
            requested: T::TYPE_NAME,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn prefixes() {
        assert!(validate_prefix("rt_12345").is_ok());
        assert!(validate_prefix(&"a".repeat(MAX_PREFIX_LEN)).is_ok());
        assert!(validate_prefix("").is_err());
        assert!(validate_prefix(&"a".repeat(MAX_PREFIX_LEN + 1)).is_err());
        assert!(validate_prefix("Upper").is_err());
        assert!(validate_prefix("a-b").is_err());
        assert!(validate_prefix("a/b").is_err());
        assert_eq!(iceoryx2_prefix("x1"), "bf-x1-");
    }
}
