//! One error type per operation. iceoryx2's own error values are carried as
//! their `Debug` text (`detail`), so no other crate needs iceoryx2's types.

use thiserror::Error;

use crate::bounds::Reject;
use crate::channel::Channel;

/// [`crate::Session::open`] failed.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum SessionError {
    /// The prefix is empty, too long, or has a byte outside `[a-z0-9_]`.
    #[error("invalid session prefix {prefix:?}: {reason}")]
    InvalidPrefix {
        /// The prefix given.
        prefix: String,
        /// What is wrong with it.
        reason: &'static str,
    },
    /// The root path is not absolute, too long, or not valid UTF-8.
    #[error("invalid iceoryx2 root path {path:?}: {reason}")]
    InvalidRootPath {
        /// The path given.
        path: String,
        /// What is wrong with it.
        reason: &'static str,
    },
    /// The node name is too long or invalid.
    #[error("invalid node name {name:?}")]
    InvalidNodeName {
        /// The name given.
        name: String,
    },
    /// iceoryx2 could not create the node (permissions, shared memory).
    #[error("cannot create the iceoryx2 node: {detail}")]
    Node {
        /// iceoryx2's error.
        detail: String,
    },
}

/// Creating a publisher or subscriber failed.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum CreateError {
    /// The payload type is not the channel's.
    #[error("channel {channel} carries {expected}, not {requested}")]
    PayloadMismatch {
        /// The channel.
        channel: Channel,
        /// Its payload type.
        expected: &'static str,
        /// The type asked for.
        requested: &'static str,
    },
    /// The requested subscriber buffer is 0 or above the channel's maximum.
    #[error("channel {channel}: buffer of {requested} samples outside 1..={max}")]
    BufferSize {
        /// The channel.
        channel: Channel,
        /// The buffer asked for.
        requested: usize,
        /// The channel's maximum.
        max: usize,
    },
    /// The bounds given have a limit that is not finite and positive.
    #[error("channel {channel}: invalid bound {field}")]
    InvalidBounds {
        /// The channel.
        channel: Channel,
        /// The offending field.
        field: &'static str,
    },
    /// The channel already has its maximum of publishers (one).
    #[error("channel {channel} already has a publisher")]
    ChannelBusy {
        /// The channel.
        channel: Channel,
    },
    /// The service exists with other settings or another payload layout
    /// (an older or newer binary), or could not be opened or created.
    #[error("cannot open or create the {pattern} service of channel {channel}: {detail}")]
    Service {
        /// The channel.
        channel: Channel,
        /// `publish-subscribe` or `event`.
        pattern: &'static str,
        /// iceoryx2's error.
        detail: String,
    },
    /// iceoryx2 could not create the port.
    #[error("cannot create the {port} of channel {channel}: {detail}")]
    Port {
        /// The channel.
        channel: Channel,
        /// `publisher`, `subscriber`, `notifier` or `listener`.
        port: &'static str,
        /// iceoryx2's error.
        detail: String,
    },
}

/// [`crate::Publisher::send`] failed.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum SendError {
    /// The message fails its own channel's checks; nothing was sent.
    #[error("channel {channel}: refusing to send: {reason}")]
    Invalid {
        /// The channel.
        channel: Channel,
        /// The failed check.
        reason: Reject,
    },
    /// No sample memory could be loaned (subscribers hold too many).
    #[error("channel {channel}: cannot loan a sample: {detail}")]
    Loan {
        /// The channel.
        channel: Channel,
        /// iceoryx2's error.
        detail: String,
    },
    /// The sample could not be delivered.
    #[error("channel {channel}: cannot deliver: {detail}")]
    Deliver {
        /// The channel.
        channel: Channel,
        /// iceoryx2's error.
        detail: String,
    },
    /// The sample was delivered but the wake-up notification failed:
    /// subscribers see it only at their next wake-up or deadline.
    #[error("channel {channel}: sample sent, wake-up failed: {detail}")]
    Notify {
        /// The channel.
        channel: Channel,
        /// iceoryx2's error.
        detail: String,
    },
}

/// [`crate::Subscriber::try_receive`] failed.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum ReceiveError {
    /// iceoryx2 could not receive (a broken connection, too many borrows).
    #[error("channel {channel}: cannot receive: {detail}")]
    Receive {
        /// The channel.
        channel: Channel,
        /// iceoryx2's error.
        detail: String,
    },
}

/// [`crate::Subscriber::wait_until`] failed.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum WaitError {
    /// The listener or the connection check failed.
    #[error("channel {channel}: cannot wait: {detail}")]
    Wait {
        /// The channel.
        channel: Channel,
        /// iceoryx2's error.
        detail: String,
    },
}

/// [`crate::Session::scan_nodes`] failed.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum ListError {
    /// iceoryx2 could not list the nodes.
    #[error("cannot list iceoryx2 nodes: {detail}")]
    List {
        /// iceoryx2's error.
        detail: String,
    },
}

/// [`crate::Session::cleanup_dead_nodes`] failed as a whole.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum CleanupError {
    /// iceoryx2 could not list the nodes.
    #[error("cannot list iceoryx2 nodes for cleanup: {detail}")]
    List {
        /// iceoryx2's error.
        detail: String,
    },
}
