//! `beatforce bench ipc`: one-way latency of the control loop's message
//! exchange between real processes, over iceoryx2, Unix domain sockets and
//! localhost UDP, in one run on the same payloads.
//!
//! # Method
//!
//! This process is the publisher (the force sensor's side); it starts one
//! receiving process per subscriber (`beatforce bench ipc-peer`, from
//! `std::env::current_exe()`). Every message starts with a 16-byte header,
//! its sequence number and the sender's CLOCK_MONOTONIC at the moment it
//! starts sending, in ns (little endian); a payload of N bytes is N bytes on
//! every transport, header included. The receiver takes CLOCK_MONOTONIC when
//! the whole payload is available to it, and the difference is the one-way
//! latency (same machine, same clock). It sends the figure back in a 24-byte
//! acknowledgement over the same transport; the publisher sends the next
//! message once every subscriber has acknowledged (ping-pong pacing, one
//! message in flight). In the blocking discipline the publisher may sleep
//! between a send and taking its acknowledgements (`--gap-us`, and
//! `--fanout-gap-us` for the fan-out, so that its wake-up on the first
//! acknowledgement does not compete with the subscribers still being
//! woken; both 0 by default). Warm-up messages are discarded.
//!
//! * **iceoryx2** as the product uses it (`beatforce_ipc::bench`): loan a
//!   sample in shared memory, copy the payload into it, send, and in the
//!   blocking discipline notify the event service; the receiver reads the
//!   sample in place.
//! * **uds**: `SOCK_STREAM` with a 4-byte length prefix per frame (a
//!   datagram socket cannot carry 4 MiB; a seqpacket socket only with a send
//!   buffer raised beyond the system's default maximum), one `sendmsg` of
//!   prefix and payload, the receiver reads into its buffer until the frame
//!   is complete.
//! * **udp**: 127.0.0.1, a connected socket per subscriber. A payload above
//!   65 491 bytes is cut into datagrams of at most 65 507 bytes (16-byte
//!   fragment header: sequence, index, count) and reassembled in place;
//!   the latency is taken at the last fragment. The receiver asks for a
//!   receive buffer of twice the largest payload (the kernel grants at most
//!   `net.core.rmem_max`); a message with a lost fragment is counted in
//!   `lost` and left out of the figures.
//!
//! Disciplines: `blocking`, every receiver (and the publisher waiting for
//! acknowledgements) sleeps until woken — iceoryx2's event (a Unix datagram
//! socket under the hood, waited on with `ppoll(2)` as the product does) or
//! a blocking socket read; nothing is pinned. `polling`: the receiver spins
//! (iceoryx2 `receive`, socket reads with `MSG_DONTWAIT`) pinned to its own
//! core with `sched_setaffinity`, the publisher pinned to another and
//! spinning on the acknowledgements (socket writes block in both
//! disciplines: a sender sleeps while a socket buffer is full); it needs
//! a core per process, so the fan-out is polled only with
//! subscribers + 1 cores, and nothing is polled on one core.
//!
//! Fan-out: one publisher, `--fanout-subscribers` (3: controller, recorder,
//! console) receiving processes; iceoryx2 delivers one sample to all, the
//! sockets are written once per subscriber. Reported per subscriber and to
//! the last of them (the message's latency), with the ratio to the
//! single-subscriber figure of the same transport, discipline and payload.

use anyhow::{Context, Result, bail};
use beatforce_ipc::bench::{BenchNode, ByteChannelSpec, BytePublisher, ByteSubscriber, Wake};
use beatforce_ipc::monotonic_now_ns;
use clap::ValueEnum;
use serde_json::{Map, Value, json};
use std::collections::BTreeMap;
use std::io::{self, Read, Write};
use std::net::{Ipv4Addr, SocketAddr, UdpSocket};
use std::ops::Range;
use std::os::fd::{AsRawFd, RawFd};
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::PathBuf;
use std::process::{Child, ChildStdout, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Bytes of the message header: sequence number, send time (ns).
pub const HEADER_LEN: usize = 16;
/// The smallest payload the sweep accepts, bytes.
pub const MIN_PAYLOAD: usize = 32;
/// The largest payload the sweep accepts, bytes (4 MiB).
pub const MAX_PAYLOAD: usize = 4 << 20;
/// Bytes of an acknowledgement: sequence, latency (ns), subscriber index.
pub const ACK_LEN: usize = 24;
/// The sequence number of the message that ends a peer.
const STOP_SEQ: u64 = u64::MAX;
/// Payloads from this size on are measured `--large-samples` times.
const LARGE_PAYLOAD: usize = 1 << 20;
/// A peer waiting longer than this for a message gives up.
const PEER_IDLE_TIMEOUT: Duration = Duration::from_secs(30);
/// A lossless transport's acknowledgement later than this is an error.
const ACK_TIMEOUT: Duration = Duration::from_secs(10);
/// A UDP acknowledgement later than this counts the message as lost.
const UDP_ACK_TIMEOUT: Duration = Duration::from_millis(200);
/// Start-up of a peer (its "ready" line, its ports connected).
const STARTUP_TIMEOUT: Duration = Duration::from_secs(20);

/// Length prefix of a stream frame: the payload's length, u32 little endian.
pub const FRAME_PREFIX_LEN: usize = 4;

/// The largest UDP datagram payload on IPv4.
pub const UDP_MAX_DATAGRAM: usize = 65_507;
/// Fragment header of a UDP datagram: sequence u64, index u32, count u32.
pub const UDP_FRAGMENT_HEADER_LEN: usize = 16;
/// Payload bytes per UDP datagram.
pub const UDP_CHUNK: usize = UDP_MAX_DATAGRAM - UDP_FRAGMENT_HEADER_LEN;

#[derive(clap::Args)]
pub struct Args {
    /// Measured messages per case for payloads below 1 MiB.
    #[arg(long, default_value_t = 10_000, value_parser = clap::value_parser!(u64).range(1..=10_000_000))]
    samples: u64,
    /// Measured messages per case for payloads of 1 MiB and more.
    #[arg(long, default_value_t = 300, value_parser = clap::value_parser!(u64).range(1..=10_000_000))]
    large_samples: u64,
    /// Messages sent before each case's measured ones, discarded (warm-up:
    /// page faults, caches, connection set-up).
    #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u64).range(0..=1_000_000))]
    warmup: u64,
    /// The payload sweep, bytes, comma-separated; K = KiB, M = MiB
    /// (32 B to 4 MiB, header included).
    #[arg(long, value_delimiter = ',', default_value = "64,1K,64K,1M,4M", value_parser = parse_payload)]
    payloads: Vec<usize>,
    /// Payloads of the fan-out case, each one of --payloads.
    #[arg(long, value_delimiter = ',', default_value = "64,4M", value_parser = parse_payload)]
    fanout_payloads: Vec<usize>,
    /// Subscribers of the fan-out case (controller, recorder, console).
    #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u64).range(2..=8))]
    fanout_subscribers: u64,
    /// Blocking discipline, one subscriber: the publisher sleeps this long
    /// after each send before it takes the acknowledgement, µs (0: it waits
    /// for it at once; the next message follows, the receiver asleep by
    /// then). A sleep lasts at least the timer slack (~50 µs).
    #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u64).range(0..=1_000_000))]
    gap_us: u64,
    /// Blocking fan-out: the same pause, µs, so that the publisher's own
    /// wake-ups on the acknowledgements do not compete with the
    /// subscribers still being woken.
    #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u64).range(0..=1_000_000))]
    fanout_gap_us: u64,
    /// iceoryx2 prefix of the run (a-z, 0-9, _; at most 24 bytes; default
    /// `bench<pid>`). Its files are removed at the end.
    #[arg(long)]
    prefix: Option<String>,
    /// Print exactly one JSON object instead of the table.
    #[arg(long)]
    json: bool,
}

/// A transport under test.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, ValueEnum)]
pub enum Transport {
    /// iceoryx2 shared memory (publish-subscribe + event).
    Iceoryx2,
    /// Unix domain stream socket with length framing.
    Uds,
    /// UDP on 127.0.0.1, fragmented above one datagram.
    Udp,
}

impl Transport {
    const ALL: [Transport; 3] = [Transport::Iceoryx2, Transport::Uds, Transport::Udp];

    fn name(self) -> &'static str {
        match self {
            Transport::Iceoryx2 => "iceoryx2",
            Transport::Uds => "uds",
            Transport::Udp => "udp",
        }
    }
}

/// How receivers wait.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, ValueEnum)]
pub enum Discipline {
    /// Spin on a dedicated core.
    Polling,
    /// Sleep until woken.
    Blocking,
}

impl Discipline {
    const ALL: [Discipline; 2] = [Discipline::Polling, Discipline::Blocking];

    fn name(self) -> &'static str {
        match self {
            Discipline::Polling => "polling",
            Discipline::Blocking => "blocking",
        }
    }

    fn spins(self) -> bool {
        self == Discipline::Polling
    }
}

/// The receiving process (hidden `bench ipc-peer`).
#[derive(clap::Args)]
pub struct PeerArgs {
    /// Transport.
    #[arg(long, value_enum)]
    transport: Transport,
    /// Discipline.
    #[arg(long, value_enum)]
    discipline: Discipline,
    /// This subscriber's index (0-based).
    #[arg(long)]
    index: usize,
    /// Subscribers of the case.
    #[arg(long)]
    subscribers: usize,
    /// The largest payload, bytes.
    #[arg(long)]
    max_payload: usize,
    /// Pin to this CPU.
    #[arg(long)]
    cpu: Option<usize>,
    /// iceoryx2: the run's prefix.
    #[arg(long)]
    prefix: Option<String>,
    /// iceoryx2: the channel name stem (`<stem>_data`, `<stem>_ack`).
    #[arg(long)]
    channel: Option<String>,
    /// uds: the publisher's socket.
    #[arg(long)]
    socket: Option<PathBuf>,
    /// udp: the publisher's acknowledgement port on 127.0.0.1.
    #[arg(long)]
    ack_port: Option<u16>,
}

/// Parses a payload size: `64`, `1K`, `4M` (K = KiB, M = MiB; `KiB`/`MiB`
/// and `B` also accepted), 32 B to 4 MiB.
fn parse_payload(s: &str) -> Result<usize, String> {
    let t = s.trim();
    let lower = t.to_ascii_lowercase();
    let (digits, unit) = match lower.find(|c: char| !c.is_ascii_digit()) {
        Some(i) => lower.split_at(i),
        None => (lower.as_str(), ""),
    };
    let mult = match unit.trim() {
        "" | "b" => 1,
        "k" | "kib" => 1 << 10,
        "m" | "mib" => 1 << 20,
        _ => return Err(format!("{t}: expected a size such as 64, 1K or 4M")),
    };
    let n: usize = digits
        .parse()
        .map_err(|_| format!("{t}: expected a size such as 64, 1K or 4M"))?;
    let bytes = n
        .checked_mul(mult)
        .filter(|b| (MIN_PAYLOAD..=MAX_PAYLOAD).contains(b))
        .ok_or_else(|| format!("{t}: outside 32 B ..= 4 MiB"))?;
    Ok(bytes)
}

/// `64 B`, `1 KiB`, `4 MiB`.
fn format_bytes(n: usize) -> String {
    if n >= 1 << 20 && n.is_multiple_of(1 << 20) {
        format!("{} MiB", n >> 20)
    } else if n >= 1 << 10 && n.is_multiple_of(1 << 10) {
        format!("{} KiB", n >> 10)
    } else {
        format!("{n} B")
    }
}

// ---------------------------------------------------------------------------
// Wire formats

/// Writes the message header (sequence, send time) into `msg`.
fn write_header(msg: &mut [u8], seq: u64, sent_ns: u64) {
    msg[0..8].copy_from_slice(&seq.to_le_bytes());
    msg[8..HEADER_LEN].copy_from_slice(&sent_ns.to_le_bytes());
}

/// The (sequence, send time) of a message, if it is long enough.
fn read_header(msg: &[u8]) -> Option<(u64, u64)> {
    let seq = u64::from_le_bytes(msg.get(0..8)?.try_into().ok()?);
    let sent = u64::from_le_bytes(msg.get(8..HEADER_LEN)?.try_into().ok()?);
    Some((seq, sent))
}

/// An acknowledgement: what subscriber `index` measured for message `seq`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Ack {
    seq: u64,
    latency_ns: u64,
    index: u64,
}

impl Ack {
    fn encode(&self) -> [u8; ACK_LEN] {
        let mut b = [0u8; ACK_LEN];
        b[0..8].copy_from_slice(&self.seq.to_le_bytes());
        b[8..16].copy_from_slice(&self.latency_ns.to_le_bytes());
        b[16..24].copy_from_slice(&self.index.to_le_bytes());
        b
    }

    fn decode(b: &[u8]) -> Option<Self> {
        if b.len() != ACK_LEN {
            return None;
        }
        let word = |i: usize| u64::from_le_bytes(b[i..i + 8].try_into().unwrap_or([0; 8]));
        Some(Self {
            seq: word(0),
            latency_ns: word(8),
            index: word(16),
        })
    }
}

/// The length prefix of a stream frame of `len` bytes.
fn frame_prefix(len: usize) -> [u8; FRAME_PREFIX_LEN] {
    (len as u32).to_le_bytes()
}

/// Splits a byte stream into length-prefixed frames, reading straight into
/// one buffer large enough for the largest frame (no copy beyond the
/// socket read, except when a partial frame must move to the front).
struct FrameReader {
    buf: Vec<u8>,
    start: usize,
    end: usize,
    max_frame: usize,
}

impl FrameReader {
    /// Room to read past the end of a frame (the next frame's start).
    const SLACK: usize = 64 << 10;

    fn new(max_frame: usize) -> Self {
        Self {
            buf: vec![0; FRAME_PREFIX_LEN + max_frame + Self::SLACK],
            start: 0,
            end: 0,
            max_frame,
        }
    }

    /// The next complete buffered frame's payload range in [`Self::bytes`],
    /// consumed; `None` if it is not complete yet.
    fn next_frame(&mut self) -> io::Result<Option<Range<usize>>> {
        let avail = self.end - self.start;
        if avail < FRAME_PREFIX_LEN {
            return Ok(None);
        }
        let mut prefix = [0u8; FRAME_PREFIX_LEN];
        prefix.copy_from_slice(&self.buf[self.start..self.start + FRAME_PREFIX_LEN]);
        let len = u32::from_le_bytes(prefix) as usize;
        if len > self.max_frame {
            return Err(io::Error::new(
                io::ErrorKind::InvalidData,
                format!(
                    "frame of {len} bytes exceeds the maximum of {}",
                    self.max_frame
                ),
            ));
        }
        if avail < FRAME_PREFIX_LEN + len {
            return Ok(None);
        }
        let r = self.start + FRAME_PREFIX_LEN..self.start + FRAME_PREFIX_LEN + len;
        self.start = r.end;
        Ok(Some(r))
    }

    fn bytes(&self, r: Range<usize>) -> &[u8] {
        &self.buf[r]
    }

    /// One `read` into the free space (after moving a partial frame to the
    /// front if the largest frame would not fit behind it). `Ok(0)`: end of
    /// stream.
    fn fill(&mut self, read: impl FnOnce(&mut [u8]) -> io::Result<usize>) -> io::Result<usize> {
        if self.start == self.end {
            self.start = 0;
            self.end = 0;
        } else if self.buf.len() - self.start < FRAME_PREFIX_LEN + self.max_frame {
            self.buf.copy_within(self.start..self.end, 0);
            self.end -= self.start;
            self.start = 0;
        }
        if self.end == self.buf.len() {
            return Err(io::Error::new(
                io::ErrorKind::InvalidData,
                "frame buffer full without a complete frame",
            ));
        }
        let n = read(&mut self.buf[self.end..])?;
        self.end += n;
        Ok(n)
    }
}

/// Datagrams of a UDP message of `len` bytes.
fn fragment_count(len: usize) -> usize {
    len.div_ceil(UDP_CHUNK).max(1)
}

fn fragment_header(seq: u64, index: u32, count: u32) -> [u8; UDP_FRAGMENT_HEADER_LEN] {
    let mut h = [0u8; UDP_FRAGMENT_HEADER_LEN];
    h[0..8].copy_from_slice(&seq.to_le_bytes());
    h[8..12].copy_from_slice(&index.to_le_bytes());
    h[12..16].copy_from_slice(&count.to_le_bytes());
    h
}

/// Reassembles fragmented UDP messages in place: each datagram is received
/// straight into the slot its fragment most likely has (the next one in
/// order, as loopback delivers them) and moved only if it was another.
/// A message whose fragments are not all there when the next message's
/// first fragment arrives is dropped (the sender counts it as lost).
struct Reassembly {
    buf: Vec<u8>,
    received: Vec<bool>,
    seq: Option<u64>,
    count: usize,
    got: usize,
    last_len: usize,
    slot_pos: usize,
}

impl Reassembly {
    fn new(max_payload: usize) -> Self {
        let max_count = fragment_count(max_payload);
        Self {
            buf: vec![0; max_count * UDP_CHUNK],
            received: vec![false; max_count],
            seq: None,
            count: 0,
            got: 0,
            last_len: 0,
            slot_pos: 0,
        }
    }

    /// Where to receive the next datagram's chunk: the slot of the first
    /// fragment of the current message not received yet (the next one when
    /// they arrive in order), never a received one.
    fn slot(&mut self) -> &mut [u8] {
        let next = if self.seq.is_some() {
            self.received[..self.count]
                .iter()
                .position(|r| !r)
                .unwrap_or(0)
        } else {
            0
        };
        self.slot_pos = next * UDP_CHUNK;
        &mut self.buf[self.slot_pos..self.slot_pos + UDP_CHUNK]
    }

    /// Accounts the datagram just received into [`Self::slot`]: its
    /// fragment header and chunk length. `Ok(Some(len))` when the message
    /// is complete ([`Self::payload`]); `Err` for a malformed datagram
    /// (ignored by the caller).
    fn accept(
        &mut self,
        header: &[u8; UDP_FRAGMENT_HEADER_LEN],
        chunk_len: usize,
    ) -> Result<Option<usize>, &'static str> {
        let seq = u64::from_le_bytes(header[0..8].try_into().unwrap_or([0; 8]));
        let index = u32::from_le_bytes(header[8..12].try_into().unwrap_or([0; 4])) as usize;
        let count = u32::from_le_bytes(header[12..16].try_into().unwrap_or([0; 4])) as usize;
        if count == 0 || count > self.received.len() {
            return Err("fragment count out of range");
        }
        if index >= count {
            return Err("fragment index out of range");
        }
        let full = index + 1 < count;
        if (full && chunk_len != UDP_CHUNK) || chunk_len == 0 || chunk_len > UDP_CHUNK {
            return Err("fragment length");
        }
        if self.seq != Some(seq) {
            self.seq = Some(seq);
            self.count = count;
            self.got = 0;
            self.received[..count].fill(false);
        } else if self.count != count {
            return Err("fragment count changed within a message");
        }
        let target = index * UDP_CHUNK;
        if target != self.slot_pos {
            self.buf
                .copy_within(self.slot_pos..self.slot_pos + chunk_len, target);
        }
        if !self.received[index] {
            self.received[index] = true;
            self.got += 1;
        }
        if !full {
            self.last_len = chunk_len;
        }
        if self.got == self.count {
            self.seq = None;
            Ok(Some((self.count - 1) * UDP_CHUNK + self.last_len))
        } else {
            Ok(None)
        }
    }

    fn payload(&self, len: usize) -> &[u8] {
        &self.buf[..len]
    }
}

// ---------------------------------------------------------------------------
// Statistics

/// Order statistics of one set of latencies, ns.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Summary {
    p50_ns: u64,
    p99_ns: u64,
    p999_ns: u64,
    max_ns: u64,
    samples: usize,
}

/// The `per_mille`-th per-mille of sorted `v` by the nearest-rank method
/// (the smallest value with at least that share of the samples at or below
/// it).
fn percentile_sorted(v: &[u64], per_mille: usize) -> u64 {
    let rank = (per_mille * v.len()).div_ceil(1000).max(1);
    v[rank.min(v.len()) - 1]
}

impl Summary {
    /// `None` for no samples.
    fn of(samples: &mut [u64]) -> Option<Self> {
        if samples.is_empty() {
            return None;
        }
        samples.sort_unstable();
        Some(Self {
            p50_ns: percentile_sorted(samples, 500),
            p99_ns: percentile_sorted(samples, 990),
            p999_ns: percentile_sorted(samples, 999),
            max_ns: samples[samples.len() - 1],
            samples: samples.len(),
        })
    }

    fn figures_us(&self) -> [f64; 4] {
        [self.p50_ns, self.p99_ns, self.p999_ns, self.max_ns].map(us)
    }
}

fn us(ns: u64) -> f64 {
    ns as f64 / 1e3
}

fn ratio(a: u64, b: u64) -> f64 {
    let r = a as f64 / (b.max(1)) as f64;
    (r * 1e3).round() / 1e3
}

// ---------------------------------------------------------------------------
// Sockets and CPUs

/// Blocking `sendmsg` of `parts` until every byte is written (a sender
/// sleeps on a full socket buffer in both disciplines: only receivers
/// spin). The socket's send timeout (`SO_SNDTIMEO`) bounds each wait,
/// `deadline` the whole. Datagram sockets send one datagram per call, so
/// give them a single datagram's worth.
fn send_all(fd: RawFd, parts: &[&[u8]], deadline: Instant) -> io::Result<()> {
    let total: usize = parts.iter().map(|p| p.len()).sum();
    let flags = libc::MSG_NOSIGNAL;
    let mut done = 0;
    while done < total {
        let mut iov = [libc::iovec {
            iov_base: std::ptr::null_mut(),
            iov_len: 0,
        }; 4];
        let mut k = 0;
        let mut skip = done;
        for p in parts.iter().take(iov.len()) {
            if skip >= p.len() {
                skip -= p.len();
                continue;
            }
            iov[k] = libc::iovec {
                iov_base: p[skip..].as_ptr() as *mut libc::c_void,
                iov_len: p.len() - skip,
            };
            skip = 0;
            k += 1;
        }
        // SAFETY: a zeroed msghdr is a valid "no name, no control" header.
        let mut msg: libc::msghdr = unsafe { std::mem::zeroed() };
        msg.msg_iov = iov.as_mut_ptr();
        msg.msg_iovlen = k as _;
        // SAFETY: the iovecs point into `parts`, alive and unchanged for the
        // call; the kernel only reads them.
        let r = unsafe { libc::sendmsg(fd, &msg, flags) };
        if r >= 0 {
            done += r as usize;
            continue;
        }
        let e = io::Error::last_os_error();
        match e.kind() {
            io::ErrorKind::WouldBlock | io::ErrorKind::Interrupted => {
                if Instant::now() >= deadline {
                    return Err(io::Error::new(io::ErrorKind::TimedOut, "send timed out"));
                }
            }
            _ => return Err(e),
        }
    }
    Ok(())
}

/// One `recvmsg` into `bufs` in order; `MSG_DONTWAIT` when `spin`.
fn recv_into(fd: RawFd, bufs: &mut [&mut [u8]], spin: bool) -> io::Result<usize> {
    let mut iov = [libc::iovec {
        iov_base: std::ptr::null_mut(),
        iov_len: 0,
    }; 2];
    let k = bufs.len().min(iov.len());
    for (slot, b) in iov.iter_mut().zip(bufs.iter_mut()) {
        *slot = libc::iovec {
            iov_base: b.as_mut_ptr() as *mut libc::c_void,
            iov_len: b.len(),
        };
    }
    // SAFETY: a zeroed msghdr is a valid "no name, no control" header.
    let mut msg: libc::msghdr = unsafe { std::mem::zeroed() };
    msg.msg_iov = iov.as_mut_ptr();
    msg.msg_iovlen = k as _;
    let flags = if spin { libc::MSG_DONTWAIT } else { 0 };
    // SAFETY: the iovecs point into `bufs`, exclusively borrowed for the call.
    let r = unsafe { libc::recvmsg(fd, &mut msg, flags) };
    if r < 0 {
        Err(io::Error::last_os_error())
    } else {
        Ok(r as usize)
    }
}

/// Whether a receive error only means "nothing yet" (non-blocking, a
/// receive timeout, a signal).
fn is_retry(e: &io::Error) -> bool {
    matches!(
        e.kind(),
        io::ErrorKind::WouldBlock | io::ErrorKind::Interrupted | io::ErrorKind::TimedOut
    )
}

/// The CPUs this process may run on.
fn allowed_cpus() -> Vec<usize> {
    // SAFETY: a zeroed cpu_set_t is the empty set; sched_getaffinity writes
    // at most its size.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    let r = unsafe { libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) };
    if r != 0 {
        return vec![0];
    }
    (0..libc::CPU_SETSIZE as usize)
        // SAFETY: `c` is below CPU_SETSIZE.
        .filter(|&c| unsafe { libc::CPU_ISSET(c, &set) })
        .collect()
}

/// Restricts the calling thread to `cpus`.
fn set_affinity(cpus: &[usize]) -> Result<()> {
    // SAFETY: as in `allowed_cpus`; CPU_SET only for indices below CPU_SETSIZE.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    for &c in cpus {
        if c >= libc::CPU_SETSIZE as usize {
            bail!("CPU {c} out of range");
        }
        unsafe { libc::CPU_SET(c, &mut set) };
    }
    // SAFETY: a valid set of the size given.
    let r = unsafe { libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) };
    if r != 0 {
        return Err(io::Error::last_os_error())
            .with_context(|| format!("sched_setaffinity {cpus:?}"));
    }
    Ok(())
}

/// `<sysname> <release>` from uname(2).
fn kernel() -> String {
    // SAFETY: a zeroed utsname is valid storage; uname fills NUL-terminated fields.
    let mut u: libc::utsname = unsafe { std::mem::zeroed() };
    if unsafe { libc::uname(&mut u) } != 0 {
        return "unknown".into();
    }
    let field = |f: &[libc::c_char]| {
        let bytes: Vec<u8> = f
            .iter()
            .take_while(|&&c| c != 0)
            .map(|&c| c as u8)
            .collect();
        String::from_utf8_lossy(&bytes).into_owned()
    };
    format!("{} {}", field(&u.sysname), field(&u.release))
}

fn cpu_model() -> Option<String> {
    let text = std::fs::read_to_string("/proc/cpuinfo").ok()?;
    text.lines()
        .find(|l| l.starts_with("model name"))
        .and_then(|l| l.split_once(':'))
        .map(|(_, v)| v.trim().to_owned())
}

fn loadavg() -> Option<[f64; 3]> {
    let text = std::fs::read_to_string("/proc/loadavg").ok()?;
    let v: Vec<f64> = text
        .split_whitespace()
        .take(3)
        .filter_map(|x| x.parse().ok())
        .collect();
    v.try_into().ok()
}

// ---------------------------------------------------------------------------
// The publisher's side of a transport

/// The publisher's end of one case group: sends a message to every
/// subscriber and collects their acknowledgements.
trait SenderEnd {
    /// Stamps `msg` with `seq` and the time (CLOCK_MONOTONIC) and sends it
    /// to every subscriber. The time is taken when the payload is ready in
    /// the memory it is sent from (a socket sender's buffer, iceoryx2's
    /// loan) and the transport's work begins.
    fn send(&mut self, msg: &mut [u8], seq: u64) -> Result<()>;
    /// iceoryx2 only: copy the payload into the loan within the measured
    /// time (`true`, the product's `Publisher::send`) instead of building it
    /// in the loan outside it (`false`, zero copy).
    fn set_copy_in(&mut self, _copy_in: bool) {}
    /// Fills `acks[i]` with subscriber i's latency for `seq` as the
    /// acknowledgements arrive, until all are there or `timeout` (a lossy
    /// transport then leaves the missing ones `None`; the others fail).
    fn collect_acks(&mut self, seq: u64, acks: &mut [Option<u64>], timeout: Duration)
    -> Result<()>;
}

/// Stores `ack` into `acks` if it answers `seq`; whether all are in.
fn record_ack(ack: Option<Ack>, seq: u64, acks: &mut [Option<u64>]) -> bool {
    if let Some(a) = ack
        && a.seq == seq
        && let Some(slot) = acks.get_mut(a.index as usize)
    {
        *slot = Some(a.latency_ns);
    }
    acks.iter().all(Option::is_some)
}

struct IoxSender {
    publisher: BytePublisher,
    acks: ByteSubscriber,
    spin: bool,
    subscribers: usize,
    copy_in: bool,
}

impl SenderEnd for IoxSender {
    fn send(&mut self, msg: &mut [u8], seq: u64) -> Result<()> {
        let reached = if self.copy_in {
            // As `beatforce_ipc::Publisher::send`: the message is built in
            // the sender's memory and copied into the loan.
            write_header(msg, seq, monotonic_now_ns());
            self.publisher.send(msg)?
        } else {
            // Zero copy: the producer loans a sample, builds the payload in
            // it (here: copies its pattern there) and sends it. Building
            // the content is the producer's work, not the transport's (a
            // socket sender's buffer is filled before its time stamp too):
            // its duration is left out by moving the stamp forward by it.
            // Loan, stamp and send (and notify) are counted.
            let t0 = monotonic_now_ns();
            let loan = self.publisher.loan(msg.len())?;
            let t1 = monotonic_now_ns();
            let mut loan = loan.write_from_slice(msg)?;
            let t2 = monotonic_now_ns();
            write_header(loan.payload_mut(), seq, t0 + (t2 - t1));
            loan.send()?
        };
        if reached < self.subscribers {
            bail!(
                "iceoryx2: sample reached {reached} of {} subscribers",
                self.subscribers
            );
        }
        Ok(())
    }

    fn set_copy_in(&mut self, copy_in: bool) {
        self.copy_in = copy_in;
    }

    fn collect_acks(
        &mut self,
        seq: u64,
        acks: &mut [Option<u64>],
        timeout: Duration,
    ) -> Result<()> {
        let deadline = Instant::now() + timeout;
        let mut spins = 0u32;
        loop {
            while let Some(ack) = self.acks.receive_with(Ack::decode)? {
                if record_ack(ack, seq, acks) {
                    return Ok(());
                }
            }
            if self.spin {
                spins = spins.wrapping_add(1);
                if spins.is_multiple_of(1024) && Instant::now() >= deadline {
                    bail!("iceoryx2: no acknowledgement of message {seq} within {timeout:?}");
                }
                std::hint::spin_loop();
            } else {
                let left = deadline.saturating_duration_since(Instant::now());
                if left.is_zero() || !self.acks.wait(left)? && Instant::now() >= deadline {
                    bail!("iceoryx2: no acknowledgement of message {seq} within {timeout:?}");
                }
            }
        }
    }
}

struct UdsSender {
    conns: Vec<(UnixStream, FrameReader)>,
    spin: bool,
}

impl SenderEnd for UdsSender {
    fn send(&mut self, msg: &mut [u8], seq: u64) -> Result<()> {
        write_header(msg, seq, monotonic_now_ns());
        let msg = &*msg;
        let prefix = frame_prefix(msg.len());
        let deadline = Instant::now() + ACK_TIMEOUT;
        for (i, (s, _)) in self.conns.iter().enumerate() {
            send_all(s.as_raw_fd(), &[&prefix, msg], deadline)
                .with_context(|| format!("uds: send to subscriber {i}"))?;
        }
        Ok(())
    }

    fn collect_acks(
        &mut self,
        seq: u64,
        acks: &mut [Option<u64>],
        timeout: Duration,
    ) -> Result<()> {
        let deadline = Instant::now() + timeout;
        for (i, (s, reader)) in self.conns.iter_mut().enumerate() {
            let fd = s.as_raw_fd();
            while acks[i].is_none() {
                let frame = read_frame(fd, reader, self.spin, deadline)
                    .with_context(|| format!("uds: acknowledgement of subscriber {i}"))?;
                let ack = Ack::decode(reader.bytes(frame));
                record_ack(ack, seq, acks);
            }
        }
        Ok(())
    }
}

/// Reads until `reader` has a complete frame.
fn read_frame(
    fd: RawFd,
    reader: &mut FrameReader,
    spin: bool,
    deadline: Instant,
) -> io::Result<Range<usize>> {
    let mut spins = 0u32;
    loop {
        if let Some(r) = reader.next_frame()? {
            return Ok(r);
        }
        match reader.fill(|b| recv_into(fd, &mut [b], spin)) {
            Ok(0) => {
                return Err(io::Error::new(
                    io::ErrorKind::UnexpectedEof,
                    "the other end closed the connection",
                ));
            }
            Ok(_) => {}
            Err(e) if is_retry(&e) => {
                spins = spins.wrapping_add(1);
                if (!spin || spins.is_multiple_of(1024)) && Instant::now() >= deadline {
                    return Err(io::Error::new(io::ErrorKind::TimedOut, "receive timed out"));
                }
                std::hint::spin_loop();
            }
            Err(e) => return Err(e),
        }
    }
}

struct UdpSender {
    socks: Vec<UdpSocket>,
    ack: UdpSocket,
    spin: bool,
}

impl SenderEnd for UdpSender {
    fn send(&mut self, msg: &mut [u8], seq: u64) -> Result<()> {
        write_header(msg, seq, monotonic_now_ns());
        let msg = &*msg;
        let count = fragment_count(msg.len());
        let deadline = Instant::now() + ACK_TIMEOUT;
        for (i, s) in self.socks.iter().enumerate() {
            for (k, chunk) in msg.chunks(UDP_CHUNK).enumerate() {
                let h = fragment_header(seq, k as u32, count as u32);
                send_all(s.as_raw_fd(), &[&h, chunk], deadline)
                    .with_context(|| format!("udp: send to subscriber {i}"))?;
            }
        }
        Ok(())
    }

    fn collect_acks(
        &mut self,
        seq: u64,
        acks: &mut [Option<u64>],
        timeout: Duration,
    ) -> Result<()> {
        let deadline = Instant::now() + timeout.min(UDP_ACK_TIMEOUT);
        let fd = self.ack.as_raw_fd();
        let mut buf = [0u8; 64];
        let mut spins = 0u32;
        loop {
            match recv_into(fd, &mut [&mut buf], self.spin) {
                Ok(n) => {
                    if record_ack(Ack::decode(&buf[..n]), seq, acks) {
                        return Ok(());
                    }
                }
                Err(e) if is_retry(&e) => {
                    spins = spins.wrapping_add(1);
                    if (!self.spin || spins.is_multiple_of(1024)) && Instant::now() >= deadline {
                        return Ok(()); // lost: the missing ones stay None
                    }
                    std::hint::spin_loop();
                }
                Err(e) => return Err(e).context("udp: receive acknowledgement"),
            }
        }
    }
}

// ---------------------------------------------------------------------------
// The receiving process

/// A peer's end: waits for the next message and acknowledges it.
trait ReceiverEnd {
    /// The next complete message's (sequence, one-way latency in ns),
    /// the latency taken the moment it is complete.
    fn receive(&mut self) -> Result<(u64, u64)>;
    /// Sends the acknowledgement.
    fn ack(&mut self, ack: &Ack) -> Result<()>;
}

fn latency(received_ns: u64, msg: &[u8]) -> Result<(u64, u64)> {
    let (seq, sent) = read_header(msg).context("message shorter than its header")?;
    Ok((seq, received_ns.saturating_sub(sent)))
}

struct IoxReceiver {
    _node: BenchNode,
    data: ByteSubscriber,
    ack: BytePublisher,
    spin: bool,
}

impl ReceiverEnd for IoxReceiver {
    fn receive(&mut self) -> Result<(u64, u64)> {
        let deadline = Instant::now() + PEER_IDLE_TIMEOUT;
        let mut spins = 0u32;
        loop {
            if !self.spin {
                let left = deadline.saturating_duration_since(Instant::now());
                if !self.data.wait(left)? && Instant::now() >= deadline {
                    bail!("iceoryx2: no message within {PEER_IDLE_TIMEOUT:?}");
                }
            }
            let got = self.data.receive_with(|b| latency(monotonic_now_ns(), b))?;
            if let Some(r) = got {
                return r;
            }
            if self.spin {
                spins = spins.wrapping_add(1);
                if spins.is_multiple_of(4096) && Instant::now() >= deadline {
                    bail!("iceoryx2: no message within {PEER_IDLE_TIMEOUT:?}");
                }
                std::hint::spin_loop();
            }
        }
    }

    fn ack(&mut self, ack: &Ack) -> Result<()> {
        self.ack.send(&ack.encode())?;
        Ok(())
    }
}

struct UdsReceiver {
    stream: UnixStream,
    reader: FrameReader,
    spin: bool,
}

impl ReceiverEnd for UdsReceiver {
    fn receive(&mut self) -> Result<(u64, u64)> {
        let deadline = Instant::now() + PEER_IDLE_TIMEOUT;
        let r = read_frame(
            self.stream.as_raw_fd(),
            &mut self.reader,
            self.spin,
            deadline,
        )
        .context("uds: receive")?;
        let now = monotonic_now_ns();
        latency(now, self.reader.bytes(r))
    }

    fn ack(&mut self, ack: &Ack) -> Result<()> {
        let b = ack.encode();
        send_all(
            self.stream.as_raw_fd(),
            &[&frame_prefix(ACK_LEN), &b],
            Instant::now() + ACK_TIMEOUT,
        )
        .context("uds: acknowledge")
    }
}

struct UdpReceiver {
    sock: UdpSocket,
    reassembly: Reassembly,
    publisher: SocketAddr,
    spin: bool,
}

impl ReceiverEnd for UdpReceiver {
    fn receive(&mut self) -> Result<(u64, u64)> {
        let deadline = Instant::now() + PEER_IDLE_TIMEOUT;
        let fd = self.sock.as_raw_fd();
        let mut header = [0u8; UDP_FRAGMENT_HEADER_LEN];
        let mut spins = 0u32;
        loop {
            let r = recv_into(fd, &mut [&mut header, self.reassembly.slot()], self.spin);
            match r {
                Ok(n) if n > UDP_FRAGMENT_HEADER_LEN => {
                    match self.reassembly.accept(&header, n - UDP_FRAGMENT_HEADER_LEN) {
                        Ok(Some(len)) => {
                            let now = monotonic_now_ns();
                            return latency(now, self.reassembly.payload(len));
                        }
                        Ok(None) => {}
                        Err(why) => tracing::debug!(why, "udp: malformed datagram ignored"),
                    }
                }
                Ok(_) => tracing::debug!("udp: short datagram ignored"),
                Err(e) if is_retry(&e) => {
                    spins = spins.wrapping_add(1);
                    if (!self.spin || spins.is_multiple_of(4096)) && Instant::now() >= deadline {
                        bail!("udp: no message within {PEER_IDLE_TIMEOUT:?}");
                    }
                    std::hint::spin_loop();
                }
                Err(e) => return Err(e).context("udp: receive"),
            }
        }
    }

    fn ack(&mut self, ack: &Ack) -> Result<()> {
        self.sock
            .send_to(&ack.encode(), self.publisher)
            .context("udp: acknowledge")?;
        Ok(())
    }
}

/// The receive buffer a UDP receiver asks for: two of the largest messages.
fn udp_rcvbuf_request(max_payload: usize) -> usize {
    (2 * (max_payload + fragment_count(max_payload) * 1024)).max(256 << 10)
}

fn set_rcvbuf(sock: &UdpSocket, bytes: usize) -> usize {
    let fd = sock.as_raw_fd();
    let v = bytes.min(i32::MAX as usize) as libc::c_int;
    // SAFETY: a c_int option value of the size given.
    unsafe {
        libc::setsockopt(
            fd,
            libc::SOL_SOCKET,
            libc::SO_RCVBUF,
            &v as *const libc::c_int as *const libc::c_void,
            std::mem::size_of::<libc::c_int>() as libc::socklen_t,
        );
    }
    let mut got: libc::c_int = 0;
    let mut len = std::mem::size_of::<libc::c_int>() as libc::socklen_t;
    // SAFETY: writable storage of the size given.
    let r = unsafe {
        libc::getsockopt(
            fd,
            libc::SOL_SOCKET,
            libc::SO_RCVBUF,
            &mut got as *mut libc::c_int as *mut libc::c_void,
            &mut len,
        )
    };
    if r == 0 { got.max(0) as usize } else { 0 }
}

/// `beatforce bench ipc-peer`: one subscriber.
pub fn run_peer(args: PeerArgs) -> Result<()> {
    beatforce_app::init_logging();
    if let Some(cpu) = args.cpu {
        set_affinity(&[cpu])?;
    }
    if args.index >= args.subscribers || args.max_payload < MIN_PAYLOAD {
        bail!("bench ipc-peer: inconsistent arguments");
    }
    let spin = args.discipline.spins();
    let wake = if spin { Wake::Poll } else { Wake::Event };
    let mut ready = String::from("ready");
    let mut end: Box<dyn ReceiverEnd> = match args.transport {
        Transport::Iceoryx2 => {
            let prefix = args.prefix.as_deref().context("--prefix required")?;
            let channel = args.channel.as_deref().context("--channel required")?;
            let node = BenchNode::open(prefix, &format!("bench_peer_{}", args.index))?;
            let (data_spec, ack_spec) = iox_specs(channel, args.max_payload, args.subscribers);
            let data = node.subscriber(&data_spec, wake)?;
            let ack = node.publisher(&ack_spec, wake)?;
            Box::new(IoxReceiver {
                _node: node,
                data,
                ack,
                spin,
            })
        }
        Transport::Uds => {
            let path = args.socket.as_deref().context("--socket required")?;
            let stream = UnixStream::connect(path)
                .with_context(|| format!("connect to {}", path.display()))?;
            stream.set_read_timeout(Some(Duration::from_millis(100)))?;
            stream.set_write_timeout(Some(ACK_TIMEOUT))?;
            Box::new(UdsReceiver {
                stream,
                reader: FrameReader::new(args.max_payload),
                spin,
            })
        }
        Transport::Udp => {
            let port = args.ack_port.context("--ack-port required")?;
            let sock = UdpSocket::bind((Ipv4Addr::LOCALHOST, 0)).context("udp: bind")?;
            let granted = set_rcvbuf(&sock, udp_rcvbuf_request(args.max_payload));
            sock.set_read_timeout(Some(Duration::from_millis(100)))?;
            let local = sock.local_addr()?;
            ready = format!("ready {} {granted}", local.port());
            Box::new(UdpReceiver {
                sock,
                reassembly: Reassembly::new(args.max_payload),
                publisher: SocketAddr::from((Ipv4Addr::LOCALHOST, port)),
                spin,
            })
        }
    };
    {
        let mut out = io::stdout().lock();
        writeln!(out, "{ready}")?;
        out.flush()?;
    }
    loop {
        let (seq, latency_ns) = end.receive()?;
        end.ack(&Ack {
            seq,
            latency_ns,
            index: args.index as u64,
        })?;
        if seq == STOP_SEQ {
            return Ok(());
        }
    }
}

/// The data and acknowledgement channels of an iceoryx2 case group.
fn iox_specs(
    stem: &str,
    max_payload: usize,
    subscribers: usize,
) -> (ByteChannelSpec, ByteChannelSpec) {
    (
        ByteChannelSpec::new(format!("{stem}_data"), max_payload).subscribers(subscribers),
        ByteChannelSpec::new(format!("{stem}_ack"), ACK_LEN)
            .publishers(subscribers)
            .buffer(2),
    )
}

// ---------------------------------------------------------------------------
// The run

/// The peers of one case group; killed if still running when dropped.
#[derive(Default)]
struct Peers {
    children: Vec<(Child, ChildStdout)>,
}

impl Peers {
    /// Waits up to `timeout` for every peer to exit; `Err` names the first
    /// that failed or did not exit (killed then).
    fn finish(&mut self, timeout: Duration) -> Result<()> {
        let deadline = Instant::now() + timeout;
        let mut first_error = None;
        for (i, (child, _)) in self.children.iter_mut().enumerate() {
            let status = loop {
                match child.try_wait()? {
                    Some(s) => break Some(s),
                    None if Instant::now() >= deadline => break None,
                    None => std::thread::sleep(Duration::from_millis(2)),
                }
            };
            let problem = match status {
                Some(s) if s.success() => None,
                Some(s) => Some(format!("peer {i} exited with {s}")),
                None => {
                    let _ = child.kill();
                    let _ = child.wait();
                    Some(format!("peer {i} did not exit within {timeout:?}"))
                }
            };
            if first_error.is_none() {
                first_error = problem;
            }
        }
        self.children.clear();
        match first_error {
            Some(e) => bail!(e),
            None => Ok(()),
        }
    }
}

impl Drop for Peers {
    fn drop(&mut self) {
        for (child, _) in &mut self.children {
            if let Ok(None) = child.try_wait() {
                let _ = child.kill();
            }
            let _ = child.wait();
        }
    }
}

/// Removes the run's iceoryx2 files however the run ends.
struct PrefixFiles(String);

impl Drop for PrefixFiles {
    fn drop(&mut self) {
        beatforce_ipc::remove_session_files(&self.0, None);
    }
}

/// Removes a Unix socket path however the group ends.
struct SocketPath(PathBuf);

impl Drop for SocketPath {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

/// Reads one line from a peer's stdout within `timeout`.
fn read_line(out: &mut ChildStdout, timeout: Duration) -> Result<String> {
    let deadline = Instant::now() + timeout;
    let mut line = Vec::new();
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        if left.is_zero() {
            bail!("no start-up line within {timeout:?}");
        }
        let mut pfd = libc::pollfd {
            fd: out.as_raw_fd(),
            events: libc::POLLIN,
            revents: 0,
        };
        // SAFETY: one valid pollfd.
        let r = unsafe { libc::poll(&mut pfd, 1, left.as_millis().min(i32::MAX as u128) as i32) };
        if r < 0 {
            let e = io::Error::last_os_error();
            if e.kind() == io::ErrorKind::Interrupted {
                continue;
            }
            return Err(e).context("poll");
        }
        if r == 0 {
            continue;
        }
        let mut byte = [0u8; 1];
        match out.read(&mut byte)? {
            0 => bail!("exited before it was ready"),
            _ if byte[0] == b'\n' => return Ok(String::from_utf8_lossy(&line).into_owned()),
            _ => line.push(byte[0]),
        }
    }
}

/// What the whole run needs to know.
struct Plan {
    samples: u64,
    large_samples: u64,
    warmup: u64,
    gap: Duration,
    fanout_gap: Duration,
    payloads: Vec<usize>,
    fanout_payloads: Vec<usize>,
    fanout_subscribers: usize,
    prefix: String,
    cpus: Vec<usize>,
    original_cpus: Vec<usize>,
    stop: Arc<AtomicBool>,
}

impl Plan {
    fn samples_for(&self, payload: usize) -> u64 {
        if payload >= LARGE_PAYLOAD {
            self.large_samples
        } else {
            self.samples
        }
    }

    /// Affinity of the publisher and of each peer for `discipline` with
    /// `subscribers`; `None` if it cannot run on this machine.
    fn placement(
        &self,
        discipline: Discipline,
        subscribers: usize,
    ) -> Option<(Option<usize>, Vec<Option<usize>>)> {
        match discipline {
            Discipline::Blocking => Some((None, vec![None; subscribers])),
            Discipline::Polling => {
                if self.cpus.len() < subscribers + 1 {
                    return None;
                }
                Some((
                    Some(self.cpus[0]),
                    self.cpus[1..=subscribers]
                        .iter()
                        .map(|&c| Some(c))
                        .collect(),
                ))
            }
        }
    }
}

/// One measured case.
struct CaseResult {
    /// Latency to the last subscriber of each complete message.
    last: Summary,
    /// Per subscriber (one entry without fan-out).
    per_subscriber: Vec<Summary>,
    lost: u64,
    /// iceoryx2: the same case with the payload copied into the loan.
    copy_in: Option<Box<CaseResult>>,
}

fn log_case(name: &str, c: &CaseResult) {
    tracing::info!(
        "{name}: p50 {:.2} µs, p99 {:.2} µs, lost {}",
        c.last.p50_ns as f64 / 1e3,
        c.last.p99_ns as f64 / 1e3,
        c.lost
    );
}

/// The measurement loop of one group's cases.
struct Measure<'a> {
    plan: &'a Plan,
    sender: &'a mut dyn SenderEnd,
    acks: &'a mut Vec<Option<u64>>,
    seq: &'a mut u64,
    timeout: Duration,
    spin: bool,
    /// Blocking: the pause between a send and taking its acknowledgements.
    gap: Duration,
}

impl Measure<'_> {
    /// Warm-up, then the measured messages of `payload` bytes.
    fn case(&mut self, payload: usize) -> Result<CaseResult> {
        let plan = self.plan;
        let samples = plan.samples_for(payload) as usize;
        let subscribers = self.acks.len();
        let mut msg: Vec<u8> = (0..payload).map(|i| (i % 251) as u8).collect();
        let mut per: Vec<Vec<u64>> = vec![Vec::with_capacity(samples); subscribers];
        let mut last = Vec::with_capacity(samples);
        let mut lost = 0u64;
        for i in 0..plan.warmup + samples as u64 {
            if plan.stop.load(Ordering::Relaxed) {
                bail!("interrupted");
            }
            *self.seq += 1;
            let seq = *self.seq;
            self.acks.fill(None);
            self.sender.send(&mut msg, seq)?;
            if !self.spin && !self.gap.is_zero() {
                std::thread::sleep(self.gap);
            }
            self.sender.collect_acks(seq, self.acks, self.timeout)?;
            if i < plan.warmup {
                continue;
            }
            if self.acks.iter().all(Option::is_some) {
                let mut worst = 0;
                for (k, a) in self.acks.iter().enumerate() {
                    let v = a.unwrap_or(0);
                    per[k].push(v);
                    worst = worst.max(v);
                }
                last.push(worst);
            } else {
                lost += 1;
            }
        }
        let Some(last_summary) = Summary::of(&mut last) else {
            bail!("every message was lost");
        };
        let per_subscriber = per
            .iter_mut()
            .map(|v| Summary::of(v).unwrap_or(last_summary))
            .collect();
        Ok(CaseResult {
            last: last_summary,
            per_subscriber,
            lost,
            copy_in: None,
        })
    }
}

/// Runs every payload of one (transport, discipline, subscribers) group
/// with one set of peers.
fn run_group(
    plan: &Plan,
    node: &BenchNode,
    group: usize,
    transport: Transport,
    discipline: Discipline,
    subscribers: usize,
    payloads: &[usize],
) -> Result<BTreeMap<usize, CaseResult>> {
    let Some((own_cpu, peer_cpus)) = plan.placement(discipline, subscribers) else {
        bail!("internal: group not placeable");
    };
    match own_cpu {
        Some(c) => set_affinity(&[c])?,
        None => set_affinity(&plan.original_cpus)?,
    }
    let max_payload = payloads.iter().copied().max().unwrap_or(MIN_PAYLOAD);
    let spin = discipline.spins();
    let wake = if spin { Wake::Poll } else { Wake::Event };
    let exe = std::env::current_exe().context("locate the beatforce executable")?;
    let mut peers = Peers::default();
    let spawn = |index: usize, extra: &[String]| -> Result<(Child, ChildStdout)> {
        let mut cmd = Command::new(&exe);
        cmd.args(["bench", "ipc-peer", "--transport", transport.name()])
            .args(["--discipline", discipline.name()])
            .args(["--index", &index.to_string()])
            .args(["--subscribers", &subscribers.to_string()])
            .args(["--max-payload", &max_payload.to_string()])
            .args(extra)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit());
        if let Some(c) = peer_cpus[index] {
            cmd.args(["--cpu", &c.to_string()]);
        }
        let mut child = cmd.spawn().context("start bench ipc-peer")?;
        let out = child.stdout.take().context("peer stdout")?;
        Ok((child, out))
    };
    let mut sender: Box<dyn SenderEnd> = match transport {
        Transport::Iceoryx2 => {
            let stem = format!("g{group}");
            let (data_spec, ack_spec) = iox_specs(&stem, max_payload, subscribers);
            let publisher = node.publisher(&data_spec, wake)?;
            let acks = node.subscriber(&ack_spec, wake)?;
            for i in 0..subscribers {
                let extra = [
                    "--prefix".to_owned(),
                    plan.prefix.clone(),
                    "--channel".to_owned(),
                    stem.clone(),
                ];
                peers.children.push(spawn(i, &extra)?);
                let (_, out) = peers.children.last_mut().context("peer")?;
                read_line(out, STARTUP_TIMEOUT).with_context(|| format!("peer {i}"))?;
            }
            let deadline = Instant::now() + STARTUP_TIMEOUT;
            while publisher.subscriber_count() < subscribers || acks.publisher_count() < subscribers
            {
                if Instant::now() >= deadline {
                    bail!("iceoryx2: peers did not connect within {STARTUP_TIMEOUT:?}");
                }
                std::thread::sleep(Duration::from_millis(1));
            }
            Box::new(IoxSender {
                publisher,
                acks,
                spin,
                subscribers,
                copy_in: false,
            })
        }
        Transport::Uds => {
            let path = std::env::temp_dir().join(format!(
                "beatforce-bench-{}-{group}.sock",
                std::process::id()
            ));
            let _ = std::fs::remove_file(&path);
            let listener = UnixListener::bind(&path)
                .with_context(|| format!("uds: bind {}", path.display()))?;
            let guard = SocketPath(path.clone());
            let mut conns = Vec::new();
            for i in 0..subscribers {
                let extra = ["--socket".to_owned(), path.display().to_string()];
                peers.children.push(spawn(i, &extra)?);
                let (_, out) = peers.children.last_mut().context("peer")?;
                read_line(out, STARTUP_TIMEOUT).with_context(|| format!("peer {i}"))?;
                // The peer connected before it said ready: accept cannot block.
                let (s, _) = listener.accept().context("uds: accept")?;
                s.set_read_timeout(Some(Duration::from_millis(100)))?;
                s.set_write_timeout(Some(ACK_TIMEOUT))?;
                conns.push((s, FrameReader::new(ACK_LEN)));
            }
            drop(guard);
            Box::new(UdsSender { conns, spin })
        }
        Transport::Udp => {
            let ack = UdpSocket::bind((Ipv4Addr::LOCALHOST, 0)).context("udp: bind")?;
            ack.set_read_timeout(Some(Duration::from_millis(20)))?;
            let ack_port = ack.local_addr()?.port();
            let mut socks = Vec::new();
            for i in 0..subscribers {
                let extra = ["--ack-port".to_owned(), ack_port.to_string()];
                peers.children.push(spawn(i, &extra)?);
                let (_, out) = peers.children.last_mut().context("peer")?;
                let line = read_line(out, STARTUP_TIMEOUT).with_context(|| format!("peer {i}"))?;
                let mut words = line.split_whitespace().skip(1);
                let port: u16 = words
                    .next()
                    .and_then(|p| p.parse().ok())
                    .with_context(|| format!("peer {i}: bad start-up line {line:?}"))?;
                let granted: usize = words.next().and_then(|g| g.parse().ok()).unwrap_or(0);
                tracing::debug!(peer = i, granted, "udp receive buffer");
                let s = UdpSocket::bind((Ipv4Addr::LOCALHOST, 0)).context("udp: bind")?;
                s.connect((Ipv4Addr::LOCALHOST, port))
                    .context("udp: connect")?;
                s.set_write_timeout(Some(Duration::from_millis(100)))?;
                socks.push(s);
            }
            Box::new(UdpSender { socks, ack, spin })
        }
    };
    let timeout = if transport == Transport::Udp {
        UDP_ACK_TIMEOUT
    } else {
        ACK_TIMEOUT
    };
    let mut results = BTreeMap::new();
    let mut seq = 0u64;
    let mut acks = vec![None; subscribers];
    for &payload in payloads {
        let name = format!(
            "{} {} {} x{subscribers}",
            discipline.name(),
            transport.name(),
            format_bytes(payload)
        );
        let mut m = Measure {
            plan,
            sender: sender.as_mut(),
            acks: &mut acks,
            seq: &mut seq,
            timeout,
            spin,
            gap: if subscribers > 1 {
                plan.fanout_gap
            } else {
                plan.gap
            },
        };
        let mut case = m.case(payload).with_context(|| name.clone())?;
        log_case(&name, &case);
        if transport == Transport::Iceoryx2 {
            m.sender.set_copy_in(true);
            let copy = m.case(payload).with_context(|| format!("{name} copy-in"))?;
            m.sender.set_copy_in(false);
            log_case(&format!("{name} copy-in"), &copy);
            case.copy_in = Some(Box::new(copy));
        }
        results.insert(payload, case);
    }
    // Stop the peers: a stop message each acknowledges (resent over UDP).
    let mut stop_msg = vec![0u8; MIN_PAYLOAD];
    let tries = if transport == Transport::Udp { 5 } else { 1 };
    acks.fill(None);
    for _ in 0..tries {
        sender.send(&mut stop_msg, STOP_SEQ)?;
        sender.collect_acks(STOP_SEQ, &mut acks, timeout)?;
        if acks.iter().all(Option::is_some) {
            break;
        }
    }
    drop(sender);
    let finished = peers.finish(Duration::from_secs(5));
    set_affinity(&plan.original_cpus)?;
    finished?;
    Ok(results)
}

/// `beatforce bench ipc`.
pub fn run(args: Args) -> Result<()> {
    beatforce_app::init_logging();
    let started = Instant::now();
    let mut payloads = args.payloads.clone();
    payloads.sort_unstable();
    payloads.dedup();
    let mut fanout_payloads = args.fanout_payloads.clone();
    fanout_payloads.sort_unstable();
    fanout_payloads.dedup();
    if let Some(p) = fanout_payloads.iter().find(|p| !payloads.contains(p)) {
        bail!(
            "--fanout-payloads {}: not one of --payloads (the fan-out is compared with the single subscriber)",
            format_bytes(*p)
        );
    }
    let prefix = args
        .prefix
        .clone()
        .unwrap_or_else(|| format!("bench{}", std::process::id()));
    beatforce_ipc::validate_prefix(&prefix).with_context(|| format!("--prefix {prefix}"))?;
    if !beatforce_ipc::session_files(&prefix, None).is_empty() {
        bail!(
            "--prefix {prefix}: iceoryx2 files with this prefix exist (a run in progress, or left behind)"
        );
    }
    let files = PrefixFiles(prefix.clone());
    let cpus = allowed_cpus();
    let plan = Plan {
        samples: args.samples,
        large_samples: args.large_samples,
        warmup: args.warmup,
        gap: Duration::from_micros(args.gap_us),
        fanout_gap: Duration::from_micros(args.fanout_gap_us),
        payloads,
        fanout_payloads,
        fanout_subscribers: args.fanout_subscribers as usize,
        prefix,
        original_cpus: cpus.clone(),
        cpus,
        stop: beatforce_app::stop_on_signal()?,
    };
    let load_start = loadavg();
    let node = BenchNode::open(&plan.prefix, "bench_publisher")?;

    type Key = (Transport, Discipline);
    let mut single: BTreeMap<Key, BTreeMap<usize, CaseResult>> = BTreeMap::new();
    let mut fanout: BTreeMap<Key, BTreeMap<usize, CaseResult>> = BTreeMap::new();
    let mut skipped: BTreeMap<Discipline, String> = BTreeMap::new();
    let mut group = 0;
    for discipline in Discipline::ALL {
        if plan.placement(discipline, 1).is_none() {
            skipped.insert(
                discipline,
                format!("needs 2 cores, this machine has {}", plan.cpus.len()),
            );
            continue;
        }
        for transport in Transport::ALL {
            group += 1;
            let r = run_group(
                &plan,
                &node,
                group,
                transport,
                discipline,
                1,
                &plan.payloads,
            )
            .with_context(|| format!("{} {}", transport.name(), discipline.name()))?;
            single.insert((transport, discipline), r);
        }
    }
    let mut fanout_skipped: BTreeMap<Discipline, String> = BTreeMap::new();
    let n = plan.fanout_subscribers;
    for discipline in Discipline::ALL {
        if plan.placement(discipline, n).is_none() || skipped.contains_key(&discipline) {
            fanout_skipped.insert(
                discipline,
                format!(
                    "a polling fan-out to {n} needs {} cores (a spinning receiver each and the publisher), this machine has {}",
                    n + 1,
                    plan.cpus.len()
                ),
            );
            continue;
        }
        for transport in Transport::ALL {
            group += 1;
            let r = run_group(
                &plan,
                &node,
                group,
                transport,
                discipline,
                n,
                &plan.fanout_payloads,
            )
            .with_context(|| format!("fan-out {} {}", transport.name(), discipline.name()))?;
            fanout.insert((transport, discipline), r);
        }
    }
    drop(node);
    let failures = beatforce_ipc::remove_session_files(&plan.prefix, None);
    let leftovers = beatforce_ipc::session_files(&plan.prefix, None);
    if !failures.is_empty() || !leftovers.is_empty() {
        bail!("could not remove the run's iceoryx2 files: {:?}", leftovers);
    }
    drop(files);
    let report = Report {
        plan: &plan,
        single: &single,
        fanout: &fanout,
        skipped: &skipped,
        fanout_skipped: &fanout_skipped,
        load_start,
        load_end: loadavg(),
        duration_s: started.elapsed().as_secs_f64(),
    };
    let mut out = io::stdout().lock();
    if args.json {
        writeln!(out, "{}", serde_json::to_string_pretty(&report.json())?)?;
    } else {
        write!(out, "{}", report.table())?;
    }
    Ok(())
}

// ---------------------------------------------------------------------------
// Report

type Results = BTreeMap<(Transport, Discipline), BTreeMap<usize, CaseResult>>;

struct Report<'a> {
    plan: &'a Plan,
    single: &'a Results,
    fanout: &'a Results,
    skipped: &'a BTreeMap<Discipline, String>,
    fanout_skipped: &'a BTreeMap<Discipline, String>,
    load_start: Option<[f64; 3]>,
    load_end: Option<[f64; 3]>,
    duration_s: f64,
}

/// One target of the issue, evaluated on this run.
struct Target {
    name: String,
    value: f64,
    target: &'static str,
    met: bool,
}

fn stats_json(s: &Summary) -> Map<String, Value> {
    let [p50, p99, p999, max] = s.figures_us();
    let mut m = Map::new();
    m.insert("p50_us".into(), json!(p50));
    m.insert("p99_us".into(), json!(p99));
    m.insert("p999_us".into(), json!(p999));
    m.insert("max_us".into(), json!(max));
    m.insert("samples".into(), json!(s.samples));
    m
}

fn ratios_json(s: &Summary, base: &Summary) -> Value {
    json!({
        "p50": ratio(s.p50_ns, base.p50_ns),
        "p99": ratio(s.p99_ns, base.p99_ns),
        "p999": ratio(s.p999_ns, base.p999_ns),
        "max": ratio(s.max_ns, base.max_ns),
    })
}

/// A case's figures (to the last subscriber) and losses.
fn case_json(c: &CaseResult) -> Map<String, Value> {
    let mut m = stats_json(&c.last);
    m.insert("lost".into(), json!(c.lost));
    m
}

/// One row of the table.
fn table_row(
    s: &mut String,
    label: (&str, &str),
    transport: &str,
    c: &CaseResult,
    ratio_text: &str,
    tail: &str,
) {
    use std::fmt::Write as _;
    let [p50, p99, p999, max] = c.last.figures_us();
    let _ = writeln!(
        s,
        "{:<9} {:>7}  {:<13} {:>9.2} {:>9.2} {:>9.2} {:>9.2} {:>7} {:>5} {:>9}{tail}",
        label.0, label.1, transport, p50, p99, p999, max, c.last.samples, c.lost, ratio_text
    );
}

impl Report<'_> {
    fn case(&self, t: Transport, d: Discipline, payload: usize) -> Option<&CaseResult> {
        self.single.get(&(t, d))?.get(&payload)
    }

    fn fan(&self, t: Transport, d: Discipline, payload: usize) -> Option<&CaseResult> {
        self.fanout.get(&(t, d))?.get(&payload)
    }

    fn headline_payload(&self) -> usize {
        self.plan.payloads[0]
    }

    fn targets(&self) -> Vec<Target> {
        let mut v = Vec::new();
        let small = self.headline_payload();
        let large = self.plan.payloads[self.plan.payloads.len() - 1];
        let iox = Transport::Iceoryx2;
        let uds = Transport::Uds;
        let mut speedup = |payload: usize, want: f64, target: &'static str| {
            if let (Some(i), Some(u)) = (
                self.case(iox, Discipline::Polling, payload),
                self.case(uds, Discipline::Polling, payload),
            ) {
                let value = ratio(u.last.p50_ns, i.last.p50_ns);
                v.push(Target {
                    name: format!("polling {}: uds p50 / iceoryx2 p50", format_bytes(payload)),
                    value,
                    target,
                    met: value >= want,
                });
            }
        };
        speedup(small, 3.0, ">= 3");
        if large != small {
            speedup(large, 10.0, ">= 10");
        }
        for d in Discipline::ALL {
            for &payload in &self.plan.fanout_payloads {
                if let (Some(f), Some(s)) = (self.fan(iox, d, payload), self.case(iox, d, payload))
                {
                    let value = ratio(f.last.p50_ns, s.last.p50_ns);
                    v.push(Target {
                        name: format!(
                            "{} {} fan-out to {}: iceoryx2 p50 (last) / 1 subscriber",
                            d.name(),
                            format_bytes(payload),
                            self.plan.fanout_subscribers
                        ),
                        value,
                        target: "< 2",
                        met: value < 2.0,
                    });
                }
            }
        }
        if let (Some(i), Some(u)) = (
            self.case(iox, Discipline::Blocking, small),
            self.case(uds, Discipline::Blocking, small),
        ) {
            let value = ratio(i.last.p50_ns, u.last.p50_ns);
            v.push(Target {
                name: format!("blocking {}: iceoryx2 p50 / uds p50", format_bytes(small)),
                value,
                target: "<= 2",
                met: value <= 2.0,
            });
        }
        v
    }

    /// `transports.<t>.<discipline>.<payload>` (or the fan-out's) for one
    /// transport.
    fn disciplines_json(&self, t: Transport, fanout: bool) -> Map<String, Value> {
        let (results, skipped) = if fanout {
            (self.fanout, self.fanout_skipped)
        } else {
            (self.single, self.skipped)
        };
        let mut tj = Map::new();
        for d in Discipline::ALL {
            let Some(cases) = results.get(&(t, d)) else {
                if let Some(why) = skipped.get(&d) {
                    tj.insert(d.name().into(), json!({ "skipped": why }));
                }
                continue;
            };
            let mut dj = Map::new();
            for (&payload, c) in cases {
                let mut cj = case_json(c);
                if fanout {
                    cj.insert(
                        "per_subscriber".into(),
                        Value::Array(
                            c.per_subscriber
                                .iter()
                                .map(|s| Value::Object(stats_json(s)))
                                .collect(),
                        ),
                    );
                    if let Some(s) = self.case(t, d, payload) {
                        cj.insert(
                            "ratio_to_single_subscriber".into(),
                            ratios_json(&c.last, &s.last),
                        );
                    }
                }
                if let Some(copy) = &c.copy_in {
                    let mut copy_json = case_json(copy);
                    copy_json.insert("ratio_to_iceoryx2".into(), ratios_json(&copy.last, &c.last));
                    cj.insert("copy_in".into(), Value::Object(copy_json));
                }
                let base = results
                    .get(&(Transport::Iceoryx2, d))
                    .and_then(|r| r.get(&payload));
                if t != Transport::Iceoryx2
                    && let Some(base) = base
                {
                    cj.insert("ratio_to_iceoryx2".into(), ratios_json(&c.last, &base.last));
                }
                dj.insert(payload.to_string(), Value::Object(cj));
            }
            tj.insert(d.name().into(), Value::Object(dj));
        }
        tj
    }

    fn json(&self) -> Value {
        let plan = self.plan;
        let mut transports = Map::new();
        let mut fan = Map::new();
        fan.insert("subscribers".into(), json!(plan.fanout_subscribers));
        for t in Transport::ALL {
            let mut tj = Map::new();
            if let Some(c) = self.case(t, Discipline::Polling, self.headline_payload()) {
                tj.extend(
                    stats_json(&c.last)
                        .into_iter()
                        .filter(|(k, _)| k != "samples"),
                );
            }
            tj.extend(self.disciplines_json(t, false));
            transports.insert(t.name().into(), Value::Object(tj));
            fan.insert(
                t.name().into(),
                Value::Object(self.disciplines_json(t, true)),
            );
        }
        let targets: Vec<Value> = self
            .targets()
            .iter()
            .map(|t| json!({"name": t.name, "value": t.value, "target": t.target, "met": t.met}))
            .collect();
        json!({
            "machine": {
                "cores": plan.cpus.len(),
                "kernel": kernel(),
                "cpu_model": cpu_model(),
                "loadavg_start": self.load_start,
                "loadavg_end": self.load_end,
            },
            "settings": {
                "samples": plan.samples,
                "large_samples": plan.large_samples,
                "large_payload_bytes": LARGE_PAYLOAD,
                "warmup": plan.warmup,
                "gap_us": plan.gap.as_micros() as u64,
                "fanout_gap_us": plan.fanout_gap.as_micros() as u64,
                "payloads_bytes": plan.payloads,
                "fanout_payloads_bytes": plan.fanout_payloads,
                "headline_payload_bytes": self.headline_payload(),
                "udp_datagram_max_bytes": UDP_MAX_DATAGRAM,
            },
            "transports": Value::Object(transports),
            "fanout": Value::Object(fan),
            "targets": targets,
            "duration_s": (self.duration_s * 10.0).round() / 10.0,
        })
    }

    /// The rows of one discipline's cases (`fanout`: the fan-out's, with
    /// the ratio to one subscriber and the per-subscriber p50s).
    fn table_rows(&self, s: &mut String, d: Discipline, payloads: &[usize], fanout: bool) {
        for &payload in payloads {
            let mut label = (d.name(), format_bytes(payload));
            for t in Transport::ALL {
                let c = if fanout {
                    self.fan(t, d, payload)
                } else {
                    self.case(t, d, payload)
                };
                let Some(c) = c else { continue };
                let base = if fanout {
                    self.case(t, d, payload)
                } else {
                    self.case(Transport::Iceoryx2, d, payload)
                };
                let r = base.map_or(String::new(), |b| {
                    format!("{:.2}", ratio(c.last.p50_ns, b.last.p50_ns))
                });
                let tail = if fanout {
                    let per: Vec<String> = c
                        .per_subscriber
                        .iter()
                        .map(|p| format!("{:.2}", p.p50_ns as f64 / 1e3))
                        .collect();
                    format!("  [{}]", per.join(", "))
                } else {
                    String::new()
                };
                table_row(s, (label.0, &label.1), t.name(), c, &r, &tail);
                label = ("", String::new());
                if let Some(copy) = &c.copy_in {
                    let r = format!("{:.2}", ratio(copy.last.p50_ns, c.last.p50_ns));
                    table_row(s, ("", ""), "iceoryx2 copy", copy, &r, "");
                }
            }
        }
    }

    fn table(&self) -> String {
        use std::fmt::Write as _;
        let plan = self.plan;
        let mut s = String::new();
        let load = |l: Option<[f64; 3]>| l.map_or("?".to_owned(), |l| format!("{:.2}", l[0]));
        let _ = writeln!(
            s,
            "beatforce bench ipc: one-way latency, µs ({} cores, {}, load {} -> {}, {:.0} s)",
            plan.cpus.len(),
            kernel(),
            load(self.load_start),
            load(self.load_end),
            self.duration_s
        );
        let _ = writeln!(
            s,
            "(iceoryx2: loan, payload built in it (not timed: the producer's work), send; iceoryx2 copy: the payload copied into the loan, timed)"
        );
        let header = |last: &str| {
            format!(
                "{:<9} {:>7}  {:<13} {:>9} {:>9} {:>9} {:>9} {:>7} {:>5} {:>9}",
                "", "payload", "transport", "p50", "p99", "p99.9", "max", "samples", "lost", last
            )
        };
        for d in Discipline::ALL {
            if let Some(why) = self.skipped.get(&d) {
                let _ = writeln!(s, "\n{}: skipped ({why})", d.name());
                continue;
            }
            let _ = writeln!(s, "\n{}", header("/iceoryx2"));
            self.table_rows(&mut s, d, &plan.payloads, false);
        }
        let _ = writeln!(
            s,
            "\nfan-out: 1 publisher -> {} subscribers; latency to the last, its ratio to 1 subscriber, [p50 per subscriber]",
            plan.fanout_subscribers
        );
        for d in Discipline::ALL {
            if let Some(why) = self.fanout_skipped.get(&d) {
                let _ = writeln!(s, "{}: skipped ({why})", d.name());
                continue;
            }
            let _ = writeln!(s, "{}", header("/single"));
            self.table_rows(&mut s, d, &plan.fanout_payloads, true);
        }
        let _ = writeln!(s, "\ntargets (issue 8):");
        for t in self.targets() {
            let _ = writeln!(
                s,
                "  {:<62} {:>8.2}  {:<5} {}",
                t.name,
                t.value,
                t.target,
                if t.met { "met" } else { "NOT met" }
            );
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_nearest_rank() {
        let mut v: Vec<u64> = (1..=1000).rev().collect();
        let s = Summary::of(&mut v).expect("samples");
        assert_eq!(
            (s.p50_ns, s.p99_ns, s.p999_ns, s.max_ns),
            (500, 990, 999, 1000)
        );
        assert_eq!(s.samples, 1000);
        let mut one = vec![7];
        let s = Summary::of(&mut one).expect("samples");
        assert_eq!((s.p50_ns, s.p99_ns, s.p999_ns, s.max_ns), (7, 7, 7, 7));
        // 10 samples: p50 is the 5th, p99 and p99.9 the 10th.
        let mut ten: Vec<u64> = vec![10, 1, 9, 2, 8, 3, 7, 4, 6, 5];
        let s = Summary::of(&mut ten).expect("samples");
        assert_eq!((s.p50_ns, s.p99_ns, s.p999_ns), (5, 10, 10));
        assert!(Summary::of(&mut []).is_none());
        // 2000 samples: p99.9 is the 1998th.
        let mut v: Vec<u64> = (1..=2000).collect();
        assert_eq!(Summary::of(&mut v).expect("samples").p999_ns, 1998);
    }

    #[test]
    fn micro_seconds_and_ratios() {
        assert_eq!(us(1_234), 1.234);
        assert_eq!(us(0), 0.0);
        assert_eq!(ratio(3_000, 1_000), 3.0);
        assert_eq!(ratio(5, 0), 5.0);
    }

    #[test]
    fn payload_sizes() {
        assert_eq!(parse_payload("64"), Ok(64));
        assert_eq!(parse_payload("1K"), Ok(1024));
        assert_eq!(parse_payload("64KiB"), Ok(65536));
        assert_eq!(parse_payload("4m"), Ok(4 << 20));
        assert_eq!(parse_payload(" 100B "), Ok(100));
        assert!(parse_payload("16").is_err());
        assert!(parse_payload("5M").is_err());
        assert!(parse_payload("1G").is_err());
        assert!(parse_payload("x").is_err());
        assert!(parse_payload("99999999999999999999999K").is_err());
        assert_eq!(format_bytes(64), "64 B");
        assert_eq!(format_bytes(65536), "64 KiB");
        assert_eq!(format_bytes(4 << 20), "4 MiB");
        assert_eq!(format_bytes(1500), "1500 B");
    }

    #[test]
    fn header_and_ack_round_trip() {
        let mut m = vec![0u8; 64];
        write_header(&mut m, 42, 123_456_789);
        assert_eq!(read_header(&m), Some((42, 123_456_789)));
        assert_eq!(read_header(&m[..15]), None);
        assert_eq!(latency(123_456_999, &m).expect("latency"), (42, 210));
        assert_eq!(latency(1, &m).expect("latency"), (42, 0));
        let a = Ack {
            seq: 9,
            latency_ns: 1_500,
            index: 2,
        };
        assert_eq!(Ack::decode(&a.encode()), Some(a));
        assert_eq!(Ack::decode(&a.encode()[..23]), None);
        let mut acks = [None, None, None];
        assert!(!record_ack(Some(a), 9, &mut acks));
        assert!(!record_ack(Some(Ack { seq: 8, ..a }), 9, &mut acks));
        assert!(!record_ack(Some(Ack { index: 7, ..a }), 9, &mut acks));
        assert_eq!(acks, [None, None, Some(1_500)]);
        record_ack(Some(Ack { index: 0, ..a }), 9, &mut acks);
        assert!(record_ack(Some(Ack { index: 1, ..a }), 9, &mut acks));
    }

    /// A reader that hands out `stream` in pieces of the given sizes.
    fn chunked<'a>(
        stream: &'a [u8],
        sizes: &'a [usize],
    ) -> impl FnMut(&mut [u8]) -> io::Result<usize> + 'a {
        let mut pos = 0;
        let mut k = 0;
        move |buf: &mut [u8]| {
            if pos == stream.len() {
                return Ok(0);
            }
            let want = sizes.get(k).copied().unwrap_or(usize::MAX);
            k += 1;
            let n = want.min(buf.len()).min(stream.len() - pos);
            buf[..n].copy_from_slice(&stream[pos..pos + n]);
            pos += n;
            Ok(n)
        }
    }

    fn frames_of(stream: &[u8], sizes: &[usize], max: usize) -> io::Result<Vec<Vec<u8>>> {
        let mut reader = FrameReader::new(max);
        let mut read = chunked(stream, sizes);
        let mut out = Vec::new();
        loop {
            while let Some(r) = reader.next_frame()? {
                out.push(reader.bytes(r).to_vec());
            }
            if reader.fill(&mut read)? == 0 {
                if reader.start != reader.end {
                    return Err(io::Error::new(io::ErrorKind::UnexpectedEof, "partial"));
                }
                return Ok(out);
            }
        }
    }

    fn encode(frames: &[Vec<u8>]) -> Vec<u8> {
        let mut s = Vec::new();
        for f in frames {
            s.extend_from_slice(&frame_prefix(f.len()));
            s.extend_from_slice(f);
        }
        s
    }

    #[test]
    fn framing_splits_and_joins() {
        let frames = vec![vec![1u8; 10], vec![], vec![2u8; 300], vec![3u8; 7]];
        let stream = encode(&frames);
        // All at once, byte by byte, and at awkward boundaries.
        assert_eq!(frames_of(&stream, &[], 300).expect("frames"), frames);
        assert_eq!(
            frames_of(&stream, &vec![1; stream.len()], 300).expect("frames"),
            frames
        );
        assert_eq!(
            frames_of(&stream, &[3, 5, 200, 1, 1000], 300).expect("frames"),
            frames
        );
    }

    #[test]
    fn framing_moves_a_partial_frame_to_the_front() {
        // Frames as large as the maximum: the second starts near the end of
        // the buffer and must be moved to fit.
        let max = 100_000;
        let frames = vec![vec![5u8; 90_000], vec![6u8; max], vec![7u8; 3]];
        let stream = encode(&frames);
        let sizes = [90_004 + 50_000, 1_000_000];
        assert_eq!(frames_of(&stream, &sizes, max).expect("frames"), frames);
    }

    #[test]
    fn framing_rejects_oversize_and_truncated() {
        let stream = encode(&[vec![0u8; 301]]);
        let e = frames_of(&stream, &[], 300).expect_err("too large");
        assert_eq!(e.kind(), io::ErrorKind::InvalidData);
        let stream = encode(&[vec![0u8; 100]]);
        let e = frames_of(&stream[..50], &[], 300).expect_err("truncated");
        assert_eq!(e.kind(), io::ErrorKind::UnexpectedEof);
    }

    /// Delivers `msg` (sequence `seq`) to `r` as the sender fragments it,
    /// in the order `order` (indices), skipping those in `drop`.
    fn deliver(
        r: &mut Reassembly,
        msg: &[u8],
        seq: u64,
        order: &[usize],
        drop: &[usize],
    ) -> Option<Vec<u8>> {
        let chunks: Vec<&[u8]> = msg.chunks(UDP_CHUNK).collect();
        let count = chunks.len() as u32;
        let mut done = None;
        for &i in order {
            if drop.contains(&i) {
                continue;
            }
            let h = fragment_header(seq, i as u32, count);
            let slot = r.slot();
            slot[..chunks[i].len()].copy_from_slice(chunks[i]);
            if let Some(len) = r.accept(&h, chunks[i].len()).expect("well-formed") {
                done = Some(r.payload(len).to_vec());
            }
        }
        done
    }

    #[test]
    fn udp_fragments_reassemble() {
        assert_eq!(fragment_count(64), 1);
        assert_eq!(fragment_count(UDP_CHUNK), 1);
        assert_eq!(fragment_count(UDP_CHUNK + 1), 2);
        assert_eq!(fragment_count(4 << 20), 65);
        let msg: Vec<u8> = (0..3 * UDP_CHUNK - 100).map(|i| (i % 253) as u8).collect();
        let mut r = Reassembly::new(4 << 20);
        assert!(
            deliver(&mut r, &msg, 1, &[0, 1, 2], &[]) == Some(msg.clone()),
            "reassembly differs"
        );
        assert!(
            deliver(&mut r, &msg, 2, &[2, 0, 1], &[]) == Some(msg.clone()),
            "reassembly differs"
        );
        assert!(
            deliver(&mut r, &msg, 6, &[1, 2, 0], &[]) == Some(msg.clone()),
            "reassembly differs"
        );
        assert!(
            deliver(&mut r, &msg, 7, &[0, 2, 1], &[]) == Some(msg.clone()),
            "reassembly differs"
        );
        // A lost fragment: the message never completes; the next one does.
        assert_eq!(deliver(&mut r, &msg, 3, &[0, 1, 2], &[1]), None);
        assert!(
            deliver(&mut r, &msg, 4, &[0, 1, 2], &[]) == Some(msg.clone()),
            "reassembly differs"
        );
        let small = vec![9u8; 64];
        assert!(
            deliver(&mut r, &small, 5, &[0], &[]) == Some(small),
            "reassembly differs"
        );
    }

    #[test]
    fn udp_malformed_fragments_are_refused() {
        let mut r = Reassembly::new(UDP_CHUNK * 2);
        let _ = r.slot();
        assert!(r.accept(&fragment_header(1, 0, 0), 10).is_err());
        assert!(r.accept(&fragment_header(1, 0, 3), UDP_CHUNK).is_err()); // > max count
        assert!(r.accept(&fragment_header(1, 2, 2), 10).is_err());
        assert!(r.accept(&fragment_header(1, 0, 2), 10).is_err()); // a full fragment, short
        assert!(r.accept(&fragment_header(1, 1, 2), 0).is_err());
        assert_eq!(r.accept(&fragment_header(1, 0, 2), UDP_CHUNK), Ok(None));
        assert!(r.accept(&fragment_header(1, 0, 1), 10).is_err()); // count changed
    }

    #[test]
    fn polling_needs_a_core_per_process() {
        let plan = |cpus: Vec<usize>| Plan {
            samples: 1,
            large_samples: 1,
            warmup: 0,
            gap: Duration::ZERO,
            fanout_gap: Duration::ZERO,
            payloads: vec![64],
            fanout_payloads: vec![64],
            fanout_subscribers: 3,
            prefix: "p".into(),
            original_cpus: cpus.clone(),
            cpus,
            stop: Arc::new(AtomicBool::new(false)),
        };
        let two = plan(vec![0, 1]);
        assert_eq!(
            two.placement(Discipline::Polling, 1),
            Some((Some(0), vec![Some(1)]))
        );
        assert_eq!(two.placement(Discipline::Polling, 3), None);
        assert_eq!(
            two.placement(Discipline::Blocking, 3),
            Some((None, vec![None, None, None]))
        );
        assert_eq!(plan(vec![3]).placement(Discipline::Polling, 1), None);
        assert_eq!(
            plan(vec![2, 4, 6, 8]).placement(Discipline::Polling, 3),
            Some((Some(2), vec![Some(4), Some(6), Some(8)]))
        );
        assert_eq!(two.samples_for(64), 1);
    }
}
