//! # beatforce-ipc
//!
//! The zero-copy channels between beatforce's processes (d2m2-driver,
//! davinci-tracker, heart-estimator, force-controller, console, recorder),
//! over [iceoryx2] 0.10 shared memory.
//!
//! ## Invariants
//!
//! * **The only crate that knows iceoryx2.** Other crates use [`Session`],
//!   [`Publisher`], [`Subscriber`], the [`Channel`] table and the message
//!   types; no iceoryx2 type appears in this crate's API (its errors are
//!   carried as text).
//! * **Fixed-size `#[repr(C)]` payloads** ([`messages`]): no pointers, no
//!   implicit padding, `u8` for every bool and enum (with checked
//!   conversions), a stable versioned `#[type_name]` each — iceoryx2 refuses
//!   to connect mismatched types, sizes or alignments.
//! * **SI units in names** (`force_n`, `q_rad`, `qd_rad_s`, `tau_nm`,
//!   `capture_ns`). Time is CLOCK_MONOTONIC nanoseconds
//!   ([`monotonic_now_ns`]).
//! * **Validation before use.** A [`Subscriber`] returns a sample only if
//!   its sequence number increases for its publisher, every value is finite
//!   and within the channel's [`Bounds`], and it is no older than the
//!   channel's deadline at the caller's `now_ns` (validation reads no
//!   clock). Rejects are counted per reason ([`RejectCounts`]), never
//!   returned. Publishers refuse to send content that would be rejected.
//! * **Liveness is explicit**: [`Liveness::Alive`], [`Liveness::Stale`],
//!   [`Liveness::Dead`] from heartbeats and iceoryx2's node monitoring,
//!   never silence.
//! * **Isolation**: everything a [`Session`] creates carries its prefix, so
//!   sessions (simulation runs, parallel tests) never see each other.
//! * **No panics** on anything the environment can cause; one error type per
//!   operation ([`SessionError`], [`CreateError`], [`SendError`],
//!   [`ReceiveError`], [`WaitError`], [`ListError`], [`CleanupError`]).
//!
//! ## The wake-up chain
//!
//! In iceoryx2 0.10 a subscriber cannot be waited on. Each [`Channel`] is
//! therefore a publish-subscribe service *and* an event service of the same
//! name. [`Publisher::send`] loans a sample in shared memory, writes the
//! message (stamped with the next sequence number), sends it (which also
//! connects any subscriber that appeared since the last send: no explicit
//! `update_connections` is needed in 0.10 for the first sample to arrive),
//! then notifies the event service. [`Subscriber::wait_until`] returns at
//! once if a sample is waiting, otherwise blocks in `ppoll(2)` on the
//! listener's descriptor (a Unix datagram socket) until a notification, the
//! deadline, or iceoryx2's "publisher left/died" event, and then takes the
//! events with the listener's non-blocking `try_wait`. (The listener's own
//! `timed_wait` is a socket receive timeout: it ends on the kernel tick, up
//! to ~8 ms late for sub-millisecond timeouts on a 250 Hz kernel, and blocks
//! forever when the timeout rounds to zero; `ppoll` takes nanoseconds, so a
//! 0.7 ms control loop can wait on a command up to its next deadline.) The caller then
//! takes samples with [`Subscriber::try_receive`] (oldest first, for
//! recorders) or [`Subscriber::receive_latest`] (newest, for control).
//!
//! ```no_run
//! use beatforce_ipc::{
//!     Channel, JointState, JointTorqueCommand, Session, SessionConfig, SubscriberOptions,
//!     WaitOutcome, monotonic_now_ns,
//! };
//! use std::time::{Duration, Instant};
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! // Every process of one run opens a session with the same prefix.
//! let session = Session::open(&SessionConfig::new("run1").node_name("force_controller"))?;
//! let mut states = session.subscriber::<JointState>(Channel::D2m2MeasuredJs, SubscriberOptions::new())?;
//! let mut torques = session.publisher::<JointTorqueCommand>(Channel::D2m2ServoJf)?;
//!
//! loop {
//!     match states.wait_until(Instant::now() + Duration::from_millis(100))? {
//!         WaitOutcome::Ready => {}
//!         WaitOutcome::TimedOut | WaitOutcome::PublisherLeft => break, // robot silent: fail safe
//!         WaitOutcome::Interrupted => continue,
//!     }
//!     let now = monotonic_now_ns();
//!     if let Some(s) = states.receive_latest(now)? {
//!         let tau = [0.0; 5]; // the control law goes here
//!         torques.send(&JointTorqueCommand::new(now, s.step, tau))?;
//!     }
//! }
//! # Ok(())
//! # }
//! ```
//!
//! ## iceoryx2 0.10 facts this crate relies on
//!
//! * Signal handling: `NodeBuilder::signal_handling_mode(SignalHandlingMode::Disabled)`
//!   (here [`SignalHandling::Application`], the default). With the default
//!   mode iceoryx2 installs capture-only handlers for SIGINT, SIGTERM,
//!   SIGQUIT, SIGTSTP, SIGUSR1, SIGABRT, … on the first `Node::wait` (or
//!   WaitSet wait), replacing the application's; with `Disabled` it installs
//!   none (creating nodes, services and ports installs none either).
//! * Files: shared memory in `/dev/shm/bf-<prefix>-*` and files under the
//!   root path (`/tmp/iceoryx2/` by default) are created `0600` (sockets
//!   too), so every process of a session must run as the same user (or
//!   iceoryx2 be built with its `dev_permissions` feature, which beatforce
//!   never enables). iceoryx2's own `ipc::Service` also keeps a persistent
//!   `…node.0_10_0.global_mgmt` segment per prefix that it makes
//!   `rw-rw-rw-`; the channels here use `service::SessionService`, the same
//!   service without that segment (see its docs), so a session has no
//!   world-accessible file at any instant and nothing persistent.
//! * Event-service deadlines are not used: `notify` reports `MissedDeadline`
//!   after delivering, only a WaitSet observes them, and opening requires an
//!   identical deadline. Deadlines live in [`Bounds::max_age_ns`] and the
//!   liveness deadline instead.
//!
//! [iceoryx2]: https://docs.rs/iceoryx2/0.10.0

#![warn(missing_docs)]

pub mod bench;
pub mod bounds;
pub mod channel;
mod clock;
mod error;
pub mod liveness;
pub mod messages;
mod port;
mod service;
mod session;

pub use bounds::{Bounds, MAX_TRACKED_PUBLISHERS, ReceiveStats, Reject, RejectCounts, Validator};
pub use channel::{Channel, ChannelSettings};
pub use clock::monotonic_now_ns;
pub use error::{
    CleanupError, CreateError, ListError, ReceiveError, SendError, SessionError, WaitError,
};
pub use liveness::{
    HEARTBEAT_PERIOD_NS, HeartbeatMonitor, HeartbeatPublisher, LIVENESS_DEADLINE_NS, Liveness,
    LivenessTracker,
};
pub use messages::{
    ConsoleCommand, ControllerMode, ControllerState, HeartEstimate, HeartTruth, Heartbeat,
    JointState, JointTorqueCommand, MAX_HEART_RATE_HZ, Message, ModeRequest, ProcessKind,
    ProcessState, Stamp, TipWrench, TrackerStatus, TrackingSample, fault,
};
pub use port::{Publisher, SendReport, Subscriber, WaitOutcome};
pub use session::{
    CleanupReport, Delivery, MAX_PREFIX_LEN, MAX_ROOT_PATH_LEN, NodeInfo, NodeScan, NodeStatus,
    Session, SessionConfig, SignalHandling, SubscriberOptions, exposed_session_files,
    iceoryx2_prefix, remove_session_files, session_files, validate_prefix,
};
