//! Byte-slice channels for `beatforce bench ipc`: the product's way of using
//! iceoryx2, with a payload of any size up to [`MAX_SLICE_BYTES`].
//!
//! The benchmark compares iceoryx2 with Unix domain sockets and UDP on the
//! same payloads (64 B to a 4 MiB stereo frame pair), so it needs
//! publish-subscribe services of `[u8]` rather than the fixed `#[repr(C)]`
//! messages of [`crate::messages`]. Everything else is as the product does
//! it ([`crate::Session`], [`crate::Publisher`], [`crate::Subscriber`]):
//!
//! * the node is built from `Config::default()` with the iceoryx2 prefix
//!   `bf-<prefix>-` ([`crate::iceoryx2_prefix`]), iceoryx2 signal handling
//!   disabled, so a bench run's files are isolated and removed by
//!   [`crate::remove_session_files`] like a session's;
//! * each channel is a publish-subscribe service and an event service of the
//!   same name (`bench/<name>`), with the product's event ids (sample, publisher left,
//!   publisher died), safe overflow and history 0;
//! * a send loans a sample in shared memory, copies the payload into it
//!   (the product's `Publisher::send` writes its message into the loan the
//!   same way), sends it and, with [`Wake::Event`], notifies the listeners;
//!   a producer that builds its payload in place loans first
//!   ([`BytePublisher::loan`]), writes, and sends the loan;
//! * a [`Wake::Event`] subscriber sleeps in `ppoll(2)` on its listener's
//!   descriptor (a Unix datagram socket) and then drains the events with
//!   `try_wait`, exactly as [`crate::Subscriber::wait_until`]; a
//!   [`Wake::Poll`] subscriber has no listener and its caller spins on
//!   [`ByteSubscriber::receive_with`], which reads the sample in place
//!   (zero copy).
//!
//! ```no_run
//! use beatforce_ipc::bench::{BenchNode, ByteChannelSpec, Wake};
//! use std::time::Duration;
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let node = BenchNode::open("bench1", "sender")?;
//! let spec = ByteChannelSpec::new("frames", 4 << 20);
//! let mut publisher = node.publisher(&spec, Wake::Event)?;
//! let mut subscriber = node.subscriber(&spec, Wake::Event)?;
//! publisher.send(&[7u8; 64])?;
//! if subscriber.wait(Duration::from_millis(100))? {
//!     let len = subscriber.receive_with(|bytes| bytes.len())?;
//!     assert_eq!(len, Some(64));
//! }
//! # Ok(())
//! # }
//! ```

use core::mem::MaybeUninit;
use core::time::Duration;
use std::time::Instant;

use iceoryx2::config::Config;
use iceoryx2::node::Node;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::{Notifier, NotifierNotifyError};
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::{
    AllocationStrategy, BackpressureStrategy, EventId, FileDescriptorBased as _, FileName,
    NodeBuilder, NodeName, PortFactory as _, SemanticString as _, ServiceName, SignalHandlingMode,
};
use iceoryx2::sample_mut::SampleMut;
use iceoryx2::sample_mut_uninit::SampleMutUninit;
use iceoryx2::service::port_factory::{
    event as event_factory, publish_subscribe as pubsub_factory,
};
use thiserror::Error;

use crate::error::SessionError;
use crate::service::SessionService;
use crate::session::{
    EVENT_PUBLISHER_DIED, EVENT_PUBLISHER_LEFT, EVENT_SAMPLE, iceoryx2_prefix, validate_prefix,
};

/// The largest payload a bench channel carries: a 4 MiB frame and 4 KiB of
/// header room.
pub const MAX_SLICE_BYTES: usize = 4 * 1024 * 1024 + 4096;

/// Most publishers or subscribers of one bench channel.
pub const MAX_PORTS: usize = 16;

/// Event ids of the event service (as the product's channels).
const EVENT_ID_MAX: usize = 3;

/// How a subscriber learns that a sample arrived.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wake {
    /// Blocking discipline: the publisher notifies after each send and the
    /// subscriber sleeps on its listener until woken.
    Event,
    /// Polling discipline: no event service ports; the subscriber's caller
    /// spins on [`ByteSubscriber::receive_with`].
    Poll,
}

/// A bench operation failed.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum BenchError {
    /// The prefix or node name is invalid, or the node could not be created.
    #[error(transparent)]
    Session(#[from] SessionError),
    /// The channel's settings are out of range.
    #[error("bench channel {name}: {reason}")]
    InvalidSpec {
        /// The channel.
        name: String,
        /// What is wrong.
        reason: &'static str,
    },
    /// A service could not be opened or created (another run uses the name
    /// with other settings, shared memory exhausted).
    #[error("bench channel {name}: cannot open the {pattern} service: {detail}")]
    Service {
        /// The channel.
        name: String,
        /// `publish-subscribe` or `event`.
        pattern: &'static str,
        /// iceoryx2's error.
        detail: String,
    },
    /// A port could not be created.
    #[error("bench channel {name}: cannot create the {port}: {detail}")]
    Port {
        /// The channel.
        name: String,
        /// `publisher`, `subscriber`, `notifier` or `listener`.
        port: &'static str,
        /// iceoryx2's error.
        detail: String,
    },
    /// A payload longer than the channel's maximum.
    #[error("bench channel {name}: payload of {len} bytes exceeds its maximum of {max}")]
    TooLarge {
        /// The channel.
        name: String,
        /// The payload's length.
        len: usize,
        /// The channel's maximum.
        max: usize,
    },
    /// Loaning, sending or notifying failed.
    #[error("bench channel {name}: {step} failed: {detail}")]
    Send {
        /// The channel.
        name: String,
        /// `loan`, `send` or `notify`.
        step: &'static str,
        /// iceoryx2's error.
        detail: String,
    },
    /// Receiving or waiting failed.
    #[error("bench channel {name}: {step} failed: {detail}")]
    Receive {
        /// The channel.
        name: String,
        /// `receive`, `wait` or `ppoll`.
        step: &'static str,
        /// The error.
        detail: String,
    },
}

/// The settings of one bench channel. Both ends must use identical ones:
/// iceoryx2 refuses to open a service whose settings differ.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ByteChannelSpec {
    /// The channel's name; the services are `bench/<name>`.
    pub name: String,
    /// The longest payload, bytes (1 to [`MAX_SLICE_BYTES`]). Every
    /// publisher preallocates its worst-case sample count of this size.
    pub max_payload_bytes: usize,
    /// Publishers at once (1 to [`MAX_PORTS`]).
    pub max_publishers: usize,
    /// Subscribers at once (1 to [`MAX_PORTS`]).
    pub max_subscribers: usize,
    /// Each subscriber's buffer, samples (1 to 8; the product's control
    /// channels use 1: the newest value).
    pub buffer: usize,
}

impl ByteChannelSpec {
    /// One publisher, one subscriber, buffer 1.
    pub fn new(name: impl Into<String>, max_payload_bytes: usize) -> Self {
        Self {
            name: name.into(),
            max_payload_bytes,
            max_publishers: 1,
            max_subscribers: 1,
            buffer: 1,
        }
    }

    /// Sets the number of publishers.
    pub fn publishers(mut self, n: usize) -> Self {
        self.max_publishers = n;
        self
    }

    /// Sets the number of subscribers.
    pub fn subscribers(mut self, n: usize) -> Self {
        self.max_subscribers = n;
        self
    }

    /// Sets each subscriber's buffer.
    pub fn buffer(mut self, n: usize) -> Self {
        self.buffer = n;
        self
    }

    fn validate(&self) -> Result<(), BenchError> {
        let bad = |reason| {
            Err(BenchError::InvalidSpec {
                name: self.name.clone(),
                reason,
            })
        };
        if self.max_payload_bytes == 0 || self.max_payload_bytes > MAX_SLICE_BYTES {
            return bad("max_payload_bytes outside 1..=4198400");
        }
        if !(1..=MAX_PORTS).contains(&self.max_publishers) {
            return bad("max_publishers outside 1..=16");
        }
        if !(1..=MAX_PORTS).contains(&self.max_subscribers) {
            return bad("max_subscribers outside 1..=16");
        }
        if !(1..=8).contains(&self.buffer) {
            return bad("buffer outside 1..=8");
        }
        Ok(())
    }

    fn max_nodes(&self) -> usize {
        self.max_publishers + self.max_subscribers
    }
}

/// One iceoryx2 node of a bench run, isolated by its prefix like a
/// [`crate::Session`].
///
/// Its ports are not `Send` (iceoryx2's single-threaded `ipc` service).
#[derive(Debug)]
pub struct BenchNode {
    node: Node<SessionService>,
}

impl BenchNode {
    /// Opens a node in the instance `prefix` (a valid session prefix) named
    /// `node_name`; built like [`crate::Session::open`] with the default
    /// root path.
    pub fn open(prefix: &str, node_name: &str) -> Result<Self, BenchError> {
        validate_prefix(prefix)?;
        let mut config = Config::default();
        config.global.prefix = FileName::new(iceoryx2_prefix(prefix).as_bytes()).map_err(|_| {
            SessionError::InvalidPrefix {
                prefix: prefix.to_owned(),
                reason: "not a valid file name",
            }
        })?;
        let name = NodeName::new(node_name).map_err(|_| SessionError::InvalidNodeName {
            name: node_name.to_owned(),
        })?;
        let node = NodeBuilder::new()
            .config(&config)
            .name(&name)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<SessionService>()
            .map_err(|e| SessionError::Node {
                detail: format!("{e:?}"),
            })?;
        Ok(Self { node })
    }

    /// A publisher on `spec`; with [`Wake::Event`] it notifies after each send.
    pub fn publisher(
        &self,
        spec: &ByteChannelSpec,
        wake: Wake,
    ) -> Result<BytePublisher, BenchError> {
        spec.validate()?;
        let service = self.pubsub(spec)?;
        let port_err = |port, e: String| BenchError::Port {
            name: spec.name.clone(),
            port,
            detail: e,
        };
        let publisher = service
            .publisher_builder()
            .initial_max_slice_len(spec.max_payload_bytes)
            .allocation_strategy(AllocationStrategy::Static)
            .max_loaned_samples(1)
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .create()
            .map_err(|e| port_err("publisher", format!("{e:?}")))?;
        let notifier = match wake {
            Wake::Poll => None,
            Wake::Event => Some(
                self.event(spec)?
                    .notifier_builder()
                    .default_event_id(EventId::new(EVENT_SAMPLE))
                    .create()
                    .map_err(|e| port_err("notifier", format!("{e:?}")))?,
            ),
        };
        Ok(BytePublisher {
            name: spec.name.clone(),
            max_payload_bytes: spec.max_payload_bytes,
            publisher,
            notifier,
            service,
        })
    }

    /// A subscriber on `spec`; with [`Wake::Event`] it can [`ByteSubscriber::wait`].
    pub fn subscriber(
        &self,
        spec: &ByteChannelSpec,
        wake: Wake,
    ) -> Result<ByteSubscriber, BenchError> {
        spec.validate()?;
        let service = self.pubsub(spec)?;
        let port_err = |port, e: String| BenchError::Port {
            name: spec.name.clone(),
            port,
            detail: e,
        };
        // The listener first, as the product's subscriber: a sample sent
        // after the subscriber exists is then always followed by a
        // notification this listener receives.
        let listener = match wake {
            Wake::Poll => None,
            Wake::Event => Some(
                self.event(spec)?
                    .listener_builder()
                    .create()
                    .map_err(|e| port_err("listener", format!("{e:?}")))?,
            ),
        };
        let subscriber = service
            .subscriber_builder()
            .buffer_size(spec.buffer)
            .create()
            .map_err(|e| port_err("subscriber", format!("{e:?}")))?;
        Ok(ByteSubscriber {
            name: spec.name.clone(),
            subscriber,
            listener,
            service,
        })
    }

    fn service_name(
        spec: &ByteChannelSpec,
        pattern: &'static str,
    ) -> Result<ServiceName, BenchError> {
        ServiceName::new(&format!("bench/{}", spec.name)).map_err(|e| BenchError::Service {
            name: spec.name.clone(),
            pattern,
            detail: format!("{e:?}"),
        })
    }

    fn pubsub(
        &self,
        spec: &ByteChannelSpec,
    ) -> Result<pubsub_factory::PortFactory<SessionService, [u8], ()>, BenchError> {
        let name = Self::service_name(spec, "publish-subscribe")?;
        self.node
            .service_builder(&name)
            .publish_subscribe::<[u8]>()
            .enable_safe_overflow(true)
            .history_size(0)
            .subscriber_max_buffer_size(spec.buffer)
            .subscriber_max_borrowed_samples(1)
            .max_publishers(spec.max_publishers)
            .max_subscribers(spec.max_subscribers)
            .max_nodes(spec.max_nodes())
            .open_or_create()
            .map_err(|e| BenchError::Service {
                name: spec.name.clone(),
                pattern: "publish-subscribe",
                detail: format!("{e:?}"),
            })
    }

    fn event(
        &self,
        spec: &ByteChannelSpec,
    ) -> Result<event_factory::PortFactory<SessionService>, BenchError> {
        let name = Self::service_name(spec, "event")?;
        self.node
            .service_builder(&name)
            .event()
            .max_notifiers(spec.max_publishers)
            .max_listeners(spec.max_subscribers)
            .max_nodes(spec.max_nodes())
            .event_id_max_value(EVENT_ID_MAX)
            .notifier_dropped_event(EventId::new(EVENT_PUBLISHER_LEFT))
            .notifier_dead_event(EventId::new(EVENT_PUBLISHER_DIED))
            .open_or_create()
            .map_err(|e| BenchError::Service {
                name: spec.name.clone(),
                pattern: "event",
                detail: format!("{e:?}"),
            })
    }
}

/// Sends byte payloads on one bench channel.
///
/// Not `Send`: create it on the thread that uses it.
#[derive(Debug)]
pub struct BytePublisher {
    name: String,
    max_payload_bytes: usize,
    publisher: Publisher<SessionService, [u8], ()>,
    notifier: Option<Notifier<SessionService>>,
    service: pubsub_factory::PortFactory<SessionService, [u8], ()>,
}

impl BytePublisher {
    /// Subscribers connected now.
    pub fn subscriber_count(&self) -> usize {
        self.service.dynamic_config().number_of_subscribers()
    }

    /// Loans a sample of `bytes.len()` bytes in shared memory, copies
    /// `bytes` into it, delivers it to every subscriber and, with
    /// [`Wake::Event`], notifies their listeners (the product's
    /// `Publisher::send`). Returns the number of subscribers it reached.
    pub fn send(&mut self, bytes: &[u8]) -> Result<usize, BenchError> {
        self.loan_from(bytes)?.send()
    }

    /// Loans a sample of `bytes.len()` bytes in shared memory and writes
    /// `bytes` into it: [`Self::loan`] and [`LoanedUninit::write_from_slice`].
    pub fn loan_from(&mut self, bytes: &[u8]) -> Result<LoanedBytes<'_>, BenchError> {
        self.loan(bytes.len())?.write_from_slice(bytes)
    }

    /// Loans a sample of `len` bytes in shared memory, to be written (a
    /// producer that builds its payload in place: zero copy), finished with
    /// [`LoanedBytes::payload_mut`] and sent with [`LoanedBytes::send`].
    pub fn loan(&mut self, len: usize) -> Result<LoanedUninit<'_>, BenchError> {
        if len > self.max_payload_bytes {
            return Err(BenchError::TooLarge {
                name: self.name.clone(),
                len,
                max: self.max_payload_bytes,
            });
        }
        let sample = self
            .publisher
            .loan_slice_uninit(len)
            .map_err(|e| BenchError::Send {
                name: self.name.clone(),
                step: "loan",
                detail: format!("{e:?}"),
            })?;
        Ok(LoanedUninit {
            sample,
            name: &self.name,
            notifier: self.notifier.as_ref(),
        })
    }
}

/// A loaned sample in shared memory, not yet written.
pub struct LoanedUninit<'a> {
    sample: SampleMutUninit<SessionService, [MaybeUninit<u8>], ()>,
    name: &'a str,
    notifier: Option<&'a Notifier<SessionService>>,
}

impl std::fmt::Debug for LoanedUninit<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LoanedUninit")
            .field("channel", &self.name)
            .finish()
    }
}

impl<'a> LoanedUninit<'a> {
    /// Writes the whole payload (`bytes` must be as long as the loan).
    pub fn write_from_slice(mut self, bytes: &[u8]) -> Result<LoanedBytes<'a>, BenchError> {
        let len = self.sample.payload_mut().len();
        if bytes.len() != len {
            return Err(BenchError::Send {
                name: self.name.to_owned(),
                step: "write",
                detail: format!("{} bytes for a loan of {len}", bytes.len()),
            });
        }
        Ok(LoanedBytes {
            sample: self.sample.write_from_slice(bytes),
            name: self.name,
            notifier: self.notifier,
        })
    }
}

/// A loaned sample in shared memory, written, not yet sent.
pub struct LoanedBytes<'a> {
    sample: SampleMut<SessionService, [u8], ()>,
    name: &'a str,
    notifier: Option<&'a Notifier<SessionService>>,
}

impl std::fmt::Debug for LoanedBytes<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LoanedBytes")
            .field("channel", &self.name)
            .field("len", &self.sample.payload().len())
            .finish()
    }
}

impl LoanedBytes<'_> {
    /// The payload, in shared memory.
    pub fn payload_mut(&mut self) -> &mut [u8] {
        self.sample.payload_mut()
    }

    /// Delivers the sample to every subscriber and, with [`Wake::Event`],
    /// notifies their listeners. Returns the number of subscribers it reached.
    pub fn send(self) -> Result<usize, BenchError> {
        let err = |step, detail: String| BenchError::Send {
            name: self.name.to_owned(),
            step,
            detail,
        };
        let subscribers = self
            .sample
            .send()
            .map_err(|e| err("send", format!("{e:?}")))?;
        if let Some(notifier) = self.notifier {
            match notifier.notify() {
                // Only with event-service deadlines, which are not set.
                Ok(_) | Err(NotifierNotifyError::MissedDeadline) => {}
                Err(e) => return Err(err("notify", format!("{e:?}"))),
            }
        }
        Ok(subscribers)
    }
}

/// Receives byte payloads from one bench channel, in place.
///
/// Not `Send`: create it on the thread that uses it.
#[derive(Debug)]
pub struct ByteSubscriber {
    name: String,
    subscriber: Subscriber<SessionService, [u8], ()>,
    listener: Option<Listener<SessionService>>,
    service: pubsub_factory::PortFactory<SessionService, [u8], ()>,
}

impl ByteSubscriber {
    /// Publishers connected now.
    pub fn publisher_count(&self) -> usize {
        self.service.dynamic_config().number_of_publishers()
    }

    /// Takes the oldest waiting sample, if any, and returns `read` of its
    /// payload, read in place in shared memory (the sample is released
    /// when `read` returns).
    pub fn receive_with<R>(
        &mut self,
        read: impl FnOnce(&[u8]) -> R,
    ) -> Result<Option<R>, BenchError> {
        let sample = self.subscriber.receive().map_err(|e| BenchError::Receive {
            name: self.name.clone(),
            step: "receive",
            detail: format!("{e:?}"),
        })?;
        Ok(sample.map(|s| read(s.payload())))
    }

    /// Sleeps until a sample is waiting (`Ok(true)`) or `timeout` passes
    /// (`Ok(false)`), as [`crate::Subscriber::wait_until`]: returns at once
    /// if a sample is waiting, otherwise blocks in `ppoll(2)` on the
    /// listener's descriptor and drains its events. A signal ends the wait
    /// early with `Ok(false)`. With [`Wake::Poll`] it spins on the buffer
    /// instead (there is no listener).
    pub fn wait(&mut self, timeout: Duration) -> Result<bool, BenchError> {
        let deadline = Instant::now() + timeout;
        let err = |step, detail: String| BenchError::Receive {
            name: self.name.clone(),
            step,
            detail,
        };
        loop {
            let waiting = self
                .subscriber
                .has_samples()
                .map_err(|e| err("wait", format!("{e:?}")))?;
            if waiting {
                if let Some(listener) = &self.listener {
                    // Pending notifications belong to what is waiting.
                    let _ = listener.try_wait(|_| {});
                }
                return Ok(true);
            }
            let now = Instant::now();
            if now >= deadline {
                return Ok(false);
            }
            let Some(listener) = &self.listener else {
                core::hint::spin_loop();
                continue;
            };
            match poll_readable(listener, deadline - now) {
                Ok(_) => {}
                Err(e) if e == libc::EINTR => return Ok(false),
                Err(e) => return Err(err("ppoll", format!("errno {e}"))),
            }
            listener
                .try_wait(|_| {})
                .map_err(|e| err("wait", format!("{e:?}")))?;
        }
    }
}

/// Waits until `listener`'s descriptor is readable (`Ok(true)`) or
/// `timeout` passes (`Ok(false)`); `Err(errno)` on failure.
fn poll_readable(listener: &Listener<SessionService>, timeout: Duration) -> Result<bool, i32> {
    // SAFETY: the descriptor is only read for this call, while the listener
    // (which owns it) is borrowed; it is never stored or closed.
    let fd = unsafe { listener.file_descriptor().native_handle() };
    let mut pfd = libc::pollfd {
        fd,
        events: libc::POLLIN,
        revents: 0,
    };
    let ts = libc::timespec {
        tv_sec: timeout.as_secs().min(i32::MAX as u64) as libc::time_t,
        tv_nsec: timeout.subsec_nanos() as libc::c_long,
    };
    // SAFETY: one valid pollfd, a valid timespec, no signal mask.
    let r = unsafe { libc::ppoll(&mut pfd, 1, &ts, core::ptr::null()) };
    if r < 0 {
        Err(std::io::Error::last_os_error().raw_os_error().unwrap_or(0))
    } else {
        Ok(r > 0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Removes the test's iceoryx2 files, even when it fails.
    struct Cleanup(String);
    impl Drop for Cleanup {
        fn drop(&mut self) {
            crate::remove_session_files(&self.0, None);
        }
    }

    #[test]
    fn specs_are_checked() {
        let ok = ByteChannelSpec::new("x", 64);
        assert!(ok.validate().is_ok());
        assert!(ByteChannelSpec::new("x", 0).validate().is_err());
        assert!(
            ByteChannelSpec::new("x", MAX_SLICE_BYTES + 1)
                .validate()
                .is_err()
        );
        assert!(ok.clone().subscribers(0).validate().is_err());
        assert!(ok.clone().publishers(MAX_PORTS + 1).validate().is_err());
        assert!(ok.clone().buffer(9).validate().is_err());
    }

    #[test]
    fn bytes_round_trip_with_events_and_polling() {
        let cleanup = Cleanup(format!("bu{}", std::process::id()));
        let node = BenchNode::open(&cleanup.0, "unit").expect("node");
        for (name, wake) in [("ev", Wake::Event), ("poll", Wake::Poll)] {
            let spec = ByteChannelSpec::new(name, 1 << 20);
            let mut subscriber = node.subscriber(&spec, wake).expect("subscriber");
            let mut publisher = node.publisher(&spec, wake).expect("publisher");
            assert_eq!(publisher.subscriber_count(), 1);
            assert_eq!(subscriber.publisher_count(), 1);
            assert!(!subscriber.wait(Duration::from_millis(1)).expect("wait"));
            let big: Vec<u8> = (0..(1 << 20)).map(|i| (i % 251) as u8).collect();
            assert_eq!(publisher.send(&big).expect("send"), 1);
            assert!(subscriber.wait(Duration::from_secs(1)).expect("wait"));
            let same = subscriber.receive_with(|b| b == &big[..]).expect("receive");
            assert_eq!(same, Some(true));
            let mut loan = publisher.loan_from(&big[..100]).expect("loan");
            loan.payload_mut()[0] = 42;
            assert_eq!(loan.send().expect("send"), 1);
            assert!(subscriber.wait(Duration::from_secs(1)).expect("wait"));
            let first = subscriber
                .receive_with(|b| (b.len(), b[0], b[1]))
                .expect("receive");
            assert_eq!(first, Some((100, 42, big[1])));
            let loan = publisher.loan(10).expect("loan");
            assert!(loan.write_from_slice(&big[..11]).is_err());
            assert_eq!(subscriber.receive_with(|b| b.len()).expect("receive"), None);
            let too_big = vec![0u8; (1 << 20) + 1];
            assert!(matches!(
                publisher.send(&too_big),
                Err(BenchError::TooLarge { .. })
            ));
        }
        assert!(matches!(
            BenchNode::open("Bad-Prefix", "unit"),
            Err(BenchError::Session(_))
        ));
        drop(node);
        drop(cleanup);
        let left = crate::session_files(&format!("bu{}", std::process::id()), None);
        assert!(left.is_empty(), "left behind: {left:?}");
    }
}
