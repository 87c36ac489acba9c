//! Publisher and subscriber wrappers: a pub-sub port paired with an event
//! port, sequence stamping on send, validation on receive.

use core::time::Duration;
use std::time::Instant;

use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::port::notifier::{Notifier, NotifierNotifyError};
use iceoryx2::port::publisher::{Publisher as IoxPublisher, PublisherCreateError};
use iceoryx2::port::subscriber::Subscriber as IoxSubscriber;
use iceoryx2::prelude::{
    BackpressureStrategy, EventId, FileDescriptorBased as _, PortFactory as _,
};
use iceoryx2::service::port_factory::{
    event as event_factory, publish_subscribe as pubsub_factory,
};

use crate::bounds::{Bounds, ReceiveStats, Validator};
use crate::channel::Channel;
use crate::error::{CreateError, ReceiveError, SendError, WaitError};
use crate::messages::Message;
use crate::service::SessionService;
use crate::session::{Delivery, EVENT_PUBLISHER_DIED, EVENT_PUBLISHER_LEFT, EVENT_SAMPLE};

/// What a successful [`Publisher::send`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SendReport {
    /// The sequence number the sample carried.
    pub seq: u64,
    /// Subscribers it was delivered to.
    pub subscribers: usize,
}

/// Why [`Subscriber::wait_until`] returned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WaitOutcome {
    /// At least one sample is waiting (it may still fail validation).
    Ready,
    /// The deadline passed with nothing received.
    TimedOut,
    /// A publisher of the channel went away (dropped its port, or was found
    /// dead and cleaned up) and nothing is waiting.
    PublisherLeft,
    /// A signal interrupted the wait; check the application's flags.
    Interrupted,
}

/// Sends `T` on one channel and wakes its subscribers.
///
/// Not `Send`: create it on the thread that uses it.
#[derive(Debug)]
pub struct Publisher<T: Message> {
    channel: Channel,
    bounds: Bounds,
    next_seq: u64,
    publisher: IoxPublisher<SessionService, T, ()>,
    notifier: Notifier<SessionService>,
    service: pubsub_factory::PortFactory<SessionService, T, ()>,
}

impl<T: Message> Publisher<T> {
    pub(crate) fn create(
        channel: Channel,
        service: pubsub_factory::PortFactory<SessionService, T, ()>,
        event: event_factory::PortFactory<SessionService>,
        delivery: Delivery,
    ) -> Result<Self, CreateError> {
        let strategy = match delivery {
            Delivery::Latest => BackpressureStrategy::DiscardData,
            Delivery::Lossless => BackpressureStrategy::RetryUntilDelivered,
        };
        let publisher = service
            .publisher_builder()
            .backpressure_strategy(strategy)
            .create()
            .map_err(|e| match e {
                PublisherCreateError::ExceedsMaxSupportedPublishers => {
                    CreateError::ChannelBusy { channel }
                }
                e => CreateError::Port {
                    channel,
                    port: "publisher",
                    detail: format!("{e:?}"),
                },
            })?;
        let notifier = event
            .notifier_builder()
            .default_event_id(EventId::new(EVENT_SAMPLE))
            .create()
            .map_err(|e| CreateError::Port {
                channel,
                port: "notifier",
                detail: format!("{e:?}"),
            })?;
        Ok(Self {
            channel,
            bounds: channel.bounds(),
            next_seq: 1,
            publisher,
            notifier,
            service,
        })
    }

    /// The channel.
    pub fn channel(&self) -> Channel {
        self.channel
    }

    /// Samples sent so far (sequence numbers used, failed deliveries included).
    pub fn sent(&self) -> u64 {
        self.next_seq - 1
    }

    /// Subscribers connected now.
    pub fn subscriber_count(&self) -> usize {
        self.service.dynamic_config().number_of_subscribers()
    }

    /// Checks `msg`'s content against the channel's bounds, stamps the next
    /// sequence number, writes it into shared memory, delivers it and
    /// notifies the subscribers' listeners. The caller sets
    /// `msg.stamp.capture_ns`.
    ///
    /// A sequence number is used up even if delivery fails, so receivers see
    /// the failure as a gap.
    pub fn send(&mut self, msg: &T) -> Result<SendReport, SendError> {
        msg.check_content(&self.bounds)
            .map_err(|reason| SendError::Invalid {
                channel: self.channel,
                reason,
            })?;
        let mut m = *msg;
        let seq = self.next_seq;
        self.next_seq = self.next_seq.saturating_add(1);
        m.set_seq(seq);
        let subscribers = self.deliver(m)?;
        Ok(SendReport { seq, subscribers })
    }

    /// Sends `msg` exactly as given: no content check, the caller's sequence
    /// number. For tests that prove receivers reject bad data.
    #[cfg(feature = "fault-injection")]
    pub fn send_raw(&mut self, msg: &T) -> Result<SendReport, SendError> {
        let subscribers = self.deliver(*msg)?;
        Ok(SendReport {
            seq: msg.stamp().seq,
            subscribers,
        })
    }

    fn deliver(&self, m: T) -> Result<usize, SendError> {
        let channel = self.channel;
        let sample = self.publisher.loan_uninit().map_err(|e| SendError::Loan {
            channel,
            detail: format!("{e:?}"),
        })?;
        let sample = sample.write_payload(m);
        let subscribers = sample.send().map_err(|e| SendError::Deliver {
            channel,
            detail: format!("{e:?}"),
        })?;
        match self.notifier.notify() {
            // MissedDeadline only arises with event-service deadlines, which
            // beatforce does not set; the notification was delivered anyway.
            Ok(_) | Err(NotifierNotifyError::MissedDeadline) => Ok(subscribers),
            Err(e) => Err(SendError::Notify {
                channel,
                detail: format!("{e:?}"),
            }),
        }
    }
}

/// Receives validated `T` from one channel.
///
/// Not `Send`: create it on the thread that uses it.
#[derive(Debug)]
pub struct Subscriber<T: Message> {
    channel: Channel,
    validator: Validator,
    subscriber: IoxSubscriber<SessionService, T, ()>,
    listener: Listener<SessionService>,
    service: pubsub_factory::PortFactory<SessionService, T, ()>,
}

impl<T: Message> Subscriber<T> {
    pub(crate) fn create(
        channel: Channel,
        service: pubsub_factory::PortFactory<SessionService, T, ()>,
        event: event_factory::PortFactory<SessionService>,
        buffer: usize,
        bounds: Bounds,
    ) -> Result<Self, CreateError> {
        // The listener first: a sample sent after the subscriber exists is
        // then always followed by a notification this listener receives.
        let listener = event
            .listener_builder()
            .create()
            .map_err(|e| CreateError::Port {
                channel,
                port: "listener",
                detail: format!("{e:?}"),
            })?;
        let subscriber = service
            .subscriber_builder()
            .buffer_size(buffer)
            .create()
            .map_err(|e| CreateError::Port {
                channel,
                port: "subscriber",
                detail: format!("{e:?}"),
            })?;
        Ok(Self {
            channel,
            validator: Validator::new(bounds),
            subscriber,
            listener,
            service,
        })
    }

    /// The channel.
    pub fn channel(&self) -> Channel {
        self.channel
    }

    /// The bounds samples are checked against.
    pub fn bounds(&self) -> &Bounds {
        self.validator.bounds()
    }

    /// Accepted, rejected (per reason) and lost samples so far.
    pub fn stats(&self) -> ReceiveStats {
        self.validator.stats()
    }

    /// Publishers connected now (0 or 1 on beatforce channels).
    pub fn publisher_count(&self) -> usize {
        self.service.dynamic_config().number_of_publishers()
    }

    /// The oldest waiting sample that passes validation at `now_ns` (the
    /// caller's monotonic time, ns), or `None`. Rejected samples on the way
    /// are counted and dropped. Recorders call this until `None`.
    pub fn try_receive(&mut self, now_ns: u64) -> Result<Option<T>, ReceiveError> {
        loop {
            let sample = self
                .subscriber
                .receive()
                .map_err(|e| ReceiveError::Receive {
                    channel: self.channel,
                    detail: format!("{e:?}"),
                })?;
            let Some(sample) = sample else {
                return Ok(None);
            };
            let origin = sample.origin().value();
            let msg = *sample.payload();
            drop(sample);
            if self.validator.check(origin, &msg, now_ns).is_ok() {
                return Ok(Some(msg));
            }
        }
    }

    /// Drains every waiting sample and returns the newest valid one.
    /// Control consumers call this.
    pub fn receive_latest(&mut self, now_ns: u64) -> Result<Option<T>, ReceiveError> {
        let mut latest = None;
        while let Some(m) = self.try_receive(now_ns)? {
            latest = Some(m);
        }
        Ok(latest)
    }

    /// Blocks until a sample is waiting, a publisher leaves, or `deadline`.
    /// Returns at once if a sample is already waiting; spurious wake-ups
    /// (a notification whose sample was already taken) are absorbed.
    pub fn wait_until(&mut self, deadline: Instant) -> Result<WaitOutcome, WaitError> {
        let channel = self.channel;
        let wait_err = |detail: String| WaitError::Wait { channel, detail };
        loop {
            if self
                .subscriber
                .has_samples()
                .map_err(|e| wait_err(format!("{e:?}")))?
            {
                // Pending notifications belong to what is waiting: clear them.
                let _ = self.listener.try_wait(|_| {});
                return Ok(WaitOutcome::Ready);
            }
            let now = Instant::now();
            if now >= deadline {
                return Ok(WaitOutcome::TimedOut);
            }
            // Wait for the listener's socket to become readable with the
            // exact remaining time: ppoll(2) takes nanoseconds, whereas the
            // listener's own timed wait (a socket receive timeout) ends on
            // the kernel's tick, up to ~8 ms late for sub-millisecond
            // timeouts on this machine, and blocks forever when the remaining
            // time rounds to zero.
            match self.poll_listener(deadline - now) {
                Ok(false) => continue, // deadline: re-checked above
                Ok(true) => {}
                Err(e) if e == libc::EINTR => return Ok(WaitOutcome::Interrupted),
                Err(e) => return Err(wait_err(format!("ppoll: errno {e}"))),
            }
            let mut left = false;
            let r = self.listener.try_wait(|e| {
                let id = e.id.as_value();
                if id == EVENT_PUBLISHER_LEFT || id == EVENT_PUBLISHER_DIED {
                    left = true;
                }
            });
            match r {
                Ok(_) => {}
                Err(ListenerWaitError::InterruptSignal) => return Ok(WaitOutcome::Interrupted),
                Err(e) => return Err(wait_err(format!("{e:?}"))),
            }
            if left
                && !self
                    .subscriber
                    .has_samples()
                    .map_err(|e| wait_err(format!("{e:?}")))?
            {
                return Ok(WaitOutcome::PublisherLeft);
            }
        }
    }

    /// Waits until the listener's descriptor is readable (`Ok(true)`) or
    /// `timeout` passes (`Ok(false)`); `Err(errno)` on failure (EINTR: a
    /// signal).
    fn poll_listener(&self, timeout: Duration) -> Result<bool, i32> {
        // SAFETY: the descriptor is only read for this call, while the
        // listener (which owns it) is borrowed; it is never stored or closed.
        let fd = unsafe { self.listener.file_descriptor().native_handle() };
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

    /// [`Self::wait_until`] `timeout` from now.
    pub fn wait_for(&mut self, timeout: Duration) -> Result<WaitOutcome, WaitError> {
        let deadline = Instant::now().checked_add(timeout).unwrap_or_else(|| {
            // A timeout beyond the clock's range: wait "forever" in day-long steps.
            Instant::now() + Duration::from_secs(86_400)
        });
        self.wait_until(deadline)
    }
}
