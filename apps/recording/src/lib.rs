//! # beatforce-recording: the session-recording format
//!
//! One MCAP file per session, written by the `recorder` process and read by
//! `beatforce replay` (and Foxglove, as is).
//!
//! ## Layout
//!
//! * **One MCAP channel per [`Channel::ALL`] entry**, created up front (so an
//!   empty channel is still listed), topic `"/" + channel name`
//!   ([`topic`], e.g. `/d2m2/measured_js`), message encoding [`MESSAGE_ENCODING`]
//!   (`json`), schema encoding [`SCHEMA_ENCODING`] (`jsonschema`), schema
//!   name `beatforce.<Type>` (e.g. `beatforce.JointState`) with a JSON
//!   Schema per message type ([`Recorded::json_schema`]).
//! * **A message is one flat JSON object**: `capture_ns` and `seq` (the
//!   [`beatforce_ipc::Stamp`]) and every other field named as in the Rust
//!   struct, arrays as arrays of numbers, flags and wire enums as integers
//!   (`_pad` bytes are not written; they are zero in every valid message),
//!   e.g. `{"capture_ns":700000,"seq":2,"step":1,"force_n":[0.5,0.0,-1.25]}`.
//!   Numbers are written in the shortest form that reads back to the same
//!   `f64` (serde_json's `float_roundtrip`), so decoding is bit-exact.
//! * `log_time` = `publish_time` = the message's `capture_ns` (monotonic
//!   or, in lockstep, simulated nanoseconds); the MCAP `sequence` is the low
//!   32 bits of `seq` (the JSON `seq` is authoritative).
//! * **Metadata record [`META_NAME`] (`beatforce.session`)**: the
//!   [`SessionMeta`], one key per field, each value the field's JSON text
//!   (`"paper-fig6"` with its quotes, `0.25`, `null`, `true`).
//! * Chunked, zstd, chunk CRCs, message indexes and a summary. The header,
//!   one chunk holding every schema and channel, and the metadata come
//!   first; then the message chunks, each followed by its message indexes.
//!
//! ## Invariants
//!
//! * **Never a file that claims to be complete when it is not**:
//!   [`RecordingWriter::create`] writes to `FILE.partial` and
//!   [`RecordingWriter::finish`] renames it to `FILE` only once the MCAP
//!   summary and end magic are written and the file is synced.
//! * **Never an earlier recording destroyed**: a `FILE.partial` found at
//!   [`RecordingWriter::create`] (left by a killed recorder) is moved to
//!   `FILE.1.partial` (`.2.`, … : the first free one, [`aside_path`], never
//!   replacing a file) before the new `FILE.partial` is created, so a
//!   restarted recorder keeps recording and the earlier part stays
//!   readable with [`Recording::read_recovered`].
//! * **Only valid messages in, only valid messages out**: the writer refuses
//!   a message that is not the channel's type, that fails
//!   `Message::check_content(&channel.bounds())`, or a heartbeat of another
//!   process kind than its channel's (a [`RecordingError::Refused`]: nothing
//!   written, the writer still usable); the reader applies the same checks
//!   to every decoded message and rejects the file otherwise.
//! * **No partial results, no panics**: [`Recording::read`] reads the whole
//!   file (CRCs checked, the end magic required) before it returns anything;
//!   a truncated or corrupt file, a bad message, a missing metadata record is
//!   a typed [`RecordingError`], one line, naming the file (and for a message
//!   its topic and index on that topic).
//! * Per channel, messages are returned in file order, which is the order
//!   the recorder received them (per publisher: sequence order; a restarted
//!   publisher starts again at `seq` 1).
//!
//! ## Crash safety
//!
//! * **Complete chunks only, written as they close.** Chunks are assembled
//!   in memory (mcap's `disable_seeking` mode: no chunk header with
//!   placeholder lengths ever reaches the file) and a chunk is closed and
//!   handed to the kernel — chunk and message indexes, no byte kept in this
//!   process — by [`RecordingWriter::flush`], or by [`RecordingWriter::write`]
//!   once it holds [`WriterOptions::chunk_max_messages`] messages (default
//!   4096) or [`WriterOptions::chunk_max_bytes`] uncompressed bytes (default
//!   1 MiB). The recorder also flushes on a wall-clock interval
//!   (`flush_interval_s`, default 0.25 s). So, whenever the writing process
//!   is killed, the file is: a prefix of complete records, then at most one
//!   torn record.
//! * **Durability (fsync policy).** A killed process loses nothing the
//!   kernel holds, so surviving `SIGKILL` needs no `fsync`. Against an OS
//!   crash or power loss, with [`WriterOptions::sync_chunks`] (default on)
//!   a background thread `fdatasync`s the file after every flushed chunk
//!   (requests coalesce; the writing thread never waits for the disk), and
//!   [`RecordingWriter::finish`] `fsync`s before the rename.
//! * **Recovery.** [`Recording::read_recovered`] reads a finished, an
//!   unfinished (`.partial`) or a damaged file up to its last complete
//!   valid chunk and says what it kept ([`RecoveryReport`]: `complete`,
//!   chunks and messages read, bytes read and discarded, the reason it
//!   stopped). A chunk counts only whole: its CRC is checked before its
//!   messages are decoded, and one bad message drops the whole chunk and
//!   ends the read. Per channel, what it returns is a gap-free prefix of
//!   what the file holds. The strict [`Recording::read`] still rejects any
//!   such file.
//!
//! ## Example
//!
//! ```
//! use beatforce_ipc::{Channel, TipWrench};
//! use beatforce_recording::{Recording, RecordingWriter, SessionMeta};
//!
//! let dir = tempfile::tempdir().unwrap();
//! let path = dir.path().join("run.mcap");
//! let meta = SessionMeta::example();
//! let mut w = RecordingWriter::create(&path, &meta).unwrap();
//! let mut cf = TipWrench::new(700_000, 1, [0.5, 0.0, -1.25]);
//! cf.stamp.seq = 1;
//! w.write(Channel::D2m2MeasuredCf, &cf).unwrap();
//! // Flushed, the chunk is in `run.mcap.partial`: a crash now loses nothing.
//! w.flush().unwrap();
//! let (so_far, report) = Recording::read_recovered(w.partial_path()).unwrap();
//! assert_eq!(so_far.tip_wrenches, vec![cf]);
//! assert!(!report.complete && report.messages_read == 1);
//! let summary = w.finish().unwrap();
//! assert_eq!(summary.recorded["d2m2/measured_cf"], 1);
//!
//! let rec = Recording::read(&path).unwrap();
//! assert_eq!(rec.meta, meta);
//! assert_eq!(rec.tip_wrenches, vec![cf]);
//! ```

mod meta;
mod recover;
mod wire;
mod writer;

pub use meta::{RecordedDesiredForce, RecordedHeartFeed, SessionMeta};
pub use recover::RecoveryReport;
pub use wire::Recorded;
pub use writer::{MAX_CHUNK_BYTES, RecordingSummary, RecordingWriter, WriterOptions, aside_path};

use beatforce_ipc::{
    Channel, ConsoleCommand, ControllerState, HeartEstimate, HeartTruth, Heartbeat, JointState,
    JointTorqueCommand, ProcessKind, TipWrench, TrackerStatus, TrackingSample,
};
use mcap::records::Record;
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
use std::collections::HashMap;
use std::fs::File;
use std::io::Read;
use std::path::{Path, PathBuf};

/// The name of the metadata record holding the [`SessionMeta`].
pub const META_NAME: &str = "beatforce.session";
/// The schema encoding (Foxglove's well-known JSON Schema encoding).
pub const SCHEMA_ENCODING: &str = "jsonschema";
/// The message encoding.
pub const MESSAGE_ENCODING: &str = "json";

/// Largest record or chunk the reader accepts, bytes (the writer's chunks
/// are 1 MiB): corrupt lengths cannot ask for absurd allocations.
const MAX_RECORD_BYTES: usize = 64 << 20;
/// Bytes read from the file per reader request (at most).
const READ_BLOCK: usize = 1 << 20;

/// The MCAP topic of `channel`: `"/" + channel.name()`.
pub fn topic(channel: Channel) -> String {
    format!("/{}", channel.name())
}

/// Why a recording could not be written or read (one line, naming the file).
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    /// The file could not be created, written, synced or renamed.
    #[error("{path}: {action}: {detail}")]
    Io {
        /// The file.
        path: String,
        /// What failed (`cannot create`, `cannot read`, …).
        action: &'static str,
        /// The cause.
        detail: String,
    },
    /// The MCAP layer failed: not MCAP, truncated, corrupt, or a write error.
    #[error("{path}: MCAP: {detail}")]
    Mcap {
        /// The file.
        path: String,
        /// The cause.
        detail: String,
    },
    /// A message could not be written: wrong type for the channel, content
    /// outside the channel's bounds, or not encodable.
    #[error("{path}: cannot record a message on {topic}: {detail}")]
    Refused {
        /// The file.
        path: String,
        /// The topic.
        topic: String,
        /// The cause.
        detail: String,
    },
    /// A recorded message is not valid.
    #[error("{path}: message {index} on {topic}: {detail}")]
    Message {
        /// The file.
        path: String,
        /// The topic.
        topic: String,
        /// Index of the message on its topic, from 0.
        index: usize,
        /// The cause.
        detail: String,
    },
    /// A channel of the file is not as this format defines it.
    #[error("{path}: channel {topic}: {detail}")]
    Channel {
        /// The file.
        path: String,
        /// The topic.
        topic: String,
        /// The cause.
        detail: String,
    },
    /// The `beatforce.session` metadata is missing or invalid.
    #[error("{path}: metadata `{META_NAME}`: {detail}")]
    Meta {
        /// The file.
        path: String,
        /// The cause.
        detail: String,
    },
}

fn one_line(s: impl std::fmt::Display) -> String {
    s.to_string().replace('\n', " ")
}

/// `FILE.partial` for `FILE`.
pub fn partial_path(path: &Path) -> PathBuf {
    let mut s = path.as_os_str().to_owned();
    s.push(".partial");
    PathBuf::from(s)
}

fn schema_of(channel: Channel) -> (&'static str, String) {
    match channel {
        Channel::D2m2MeasuredJs => (JointState::SCHEMA_NAME, JointState::json_schema()),
        Channel::D2m2MeasuredCf => (TipWrench::SCHEMA_NAME, TipWrench::json_schema()),
        Channel::D2m2ServoJf => (
            JointTorqueCommand::SCHEMA_NAME,
            JointTorqueCommand::json_schema(),
        ),
        Channel::DavinciMeasuredCp => (TrackingSample::SCHEMA_NAME, TrackingSample::json_schema()),
        Channel::DavinciOperatingState => {
            (TrackerStatus::SCHEMA_NAME, TrackerStatus::json_schema())
        }
        Channel::HeartMeasuredCp => (HeartTruth::SCHEMA_NAME, HeartTruth::json_schema()),
        Channel::HeartEstimate => (HeartEstimate::SCHEMA_NAME, HeartEstimate::json_schema()),
        Channel::ConsoleSetpointCp => (ConsoleCommand::SCHEMA_NAME, ConsoleCommand::json_schema()),
        Channel::ControllerOperatingState => {
            (ControllerState::SCHEMA_NAME, ControllerState::json_schema())
        }
        Channel::Heartbeat(_) => (Heartbeat::SCHEMA_NAME, Heartbeat::json_schema()),
    }
}

/// A session recording, read and validated whole.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Recording {
    /// The session's flags.
    pub meta: SessionMeta,
    /// `d2m2/measured_js`.
    pub joint_states: Vec<JointState>,
    /// `d2m2/measured_cf`.
    pub tip_wrenches: Vec<TipWrench>,
    /// `d2m2/servo_jf`.
    pub torque_commands: Vec<JointTorqueCommand>,
    /// `davinci/measured_cp`.
    pub tracking_samples: Vec<TrackingSample>,
    /// `davinci/operating_state`.
    pub tracker_status: Vec<TrackerStatus>,
    /// `heart/estimate`.
    pub heart_estimates: Vec<HeartEstimate>,
    /// `heart/measured_cp`.
    pub heart_truth: Vec<HeartTruth>,
    /// `console/setpoint_cp`.
    pub console_commands: Vec<ConsoleCommand>,
    /// `controller/operating_state`.
    pub controller_states: Vec<ControllerState>,
    /// `<process>/heartbeat`, one entry per [`ProcessKind::ALL`], in that order.
    pub heartbeats: Vec<(ProcessKind, Vec<Heartbeat>)>,
}

fn decode_into<T: Recorded>(
    out: &mut Vec<T>,
    channel: Channel,
    data: &[u8],
    path: &str,
) -> Result<(), RecordingError> {
    let bad = |detail: String| RecordingError::Message {
        path: path.to_owned(),
        topic: topic(channel),
        index: out.len(),
        detail,
    };
    let m = T::decode(data).map_err(|e| bad(one_line(e)))?;
    m.check_content(&channel.bounds())
        .map_err(|r| bad(format!("content check failed: {r}")))?;
    out.push(m);
    Ok(())
}

/// What the file has defined so far: schemas, channels, the metadata. Turns
/// each MCAP record into messages of a [`Recording`]; shared by the strict
/// and the recovering reader.
struct Decoder<'a> {
    shown: &'a str,
    by_topic: HashMap<String, Channel>,
    /// MCAP channel id → our channel (None: a topic of no concern).
    ids: HashMap<u16, Option<Channel>>,
    schemas: HashMap<u16, String>,
    rec: Recording,
    meta: Option<SessionMeta>,
}

impl<'a> Decoder<'a> {
    fn new(shown: &'a str) -> Self {
        Self {
            shown,
            by_topic: Channel::ALL.iter().map(|c| (topic(*c), *c)).collect(),
            ids: HashMap::new(),
            schemas: HashMap::new(),
            rec: Recording {
                heartbeats: ProcessKind::ALL.iter().map(|k| (*k, Vec::new())).collect(),
                ..Recording::default()
            },
            meta: None,
        }
    }

    fn mcap_err(&self, detail: String) -> RecordingError {
        RecordingError::Mcap {
            path: self.shown.to_owned(),
            detail,
        }
    }

    /// Takes in one record (from a chunk or not).
    fn record(&mut self, opcode: u8, data: &[u8]) -> Result<(), RecordingError> {
        let shown = self.shown;
        // No string may overrun its record (mcap would reserve its length).
        beatforce_heart::mcap_io::check_record_lengths(opcode, data)
            .map_err(|e| self.mcap_err(e))?;
        match mcap::parse_record(opcode, data).map_err(|e| self.mcap_err(one_line(e)))? {
            Record::Schema { header, .. } => {
                self.schemas.insert(header.id, header.name);
            }
            Record::Channel(c) => {
                let ours = self.by_topic.get(&c.topic).copied();
                if let Some(ch) = ours {
                    let chan_err = |detail: String| RecordingError::Channel {
                        path: shown.to_owned(),
                        topic: c.topic.clone(),
                        detail,
                    };
                    if c.message_encoding != MESSAGE_ENCODING {
                        return Err(chan_err(format!(
                            "message encoding `{}`, expected `{MESSAGE_ENCODING}`",
                            c.message_encoding
                        )));
                    }
                    let want = schema_of(ch).0;
                    match self.schemas.get(&c.schema_id) {
                        Some(name) if name == want => {}
                        found => {
                            return Err(chan_err(format!("schema {found:?}, expected `{want}`")));
                        }
                    }
                }
                if self.ids.insert(c.id, ours).is_some_and(|old| old != ours) {
                    return Err(self.mcap_err(format!("channel id {} defined twice", c.id)));
                }
            }
            Record::Message { header, data } => {
                let ch = match self.ids.get(&header.channel_id) {
                    Some(Some(ch)) => *ch,
                    Some(None) => return Ok(()),
                    None => {
                        return Err(self.mcap_err(format!(
                            "a message on undefined channel id {}",
                            header.channel_id
                        )));
                    }
                };
                self.rec.push(ch, &data, shown)?;
            }
            Record::Metadata(m) if m.name == META_NAME => {
                if self.meta.is_some() {
                    return Err(RecordingError::Meta {
                        path: shown.to_owned(),
                        detail: "found twice".into(),
                    });
                }
                self.meta = Some(SessionMeta::from_map(&m.metadata).map_err(|detail| {
                    RecordingError::Meta {
                        path: shown.to_owned(),
                        detail,
                    }
                })?);
            }
            _ => {}
        }
        Ok(())
    }

    /// The recording, once its metadata was found.
    fn finish(self) -> Result<Recording, RecordingError> {
        let meta = self.meta.ok_or_else(|| RecordingError::Meta {
            path: self.shown.to_owned(),
            detail: "missing".into(),
        })?;
        Ok(Recording { meta, ..self.rec })
    }
}

/// Reader options shared by both readers: CRCs checked, lengths bounded.
fn reader_options() -> LinearReaderOptions {
    LinearReaderOptions::default()
        .with_prevalidate_chunk_crcs(true)
        .with_validate_data_section_crc(true)
        .with_validate_summary_section_crc(true)
        .with_check_finishes_after_end_magic(true)
        .with_record_length_limit(MAX_RECORD_BYTES)
}

impl Recording {
    /// Reads and validates the recording at `path` (see the crate docs).
    pub fn read(path: &Path) -> Result<Recording, RecordingError> {
        let shown = path.display().to_string();
        let mut file = File::open(path).map_err(|e| RecordingError::Io {
            path: shown.clone(),
            action: "cannot open",
            detail: one_line(e),
        })?;
        Self::read_from(&mut file, &shown)
    }

    /// Reads a recording from memory (`shown` names it in errors).
    pub fn from_bytes(bytes: &[u8], shown: &str) -> Result<Recording, RecordingError> {
        Self::read_from(&mut std::io::Cursor::new(bytes), shown)
    }

    fn read_from(src: &mut dyn Read, shown: &str) -> Result<Recording, RecordingError> {
        // Chunks are taken whole and decoded by `recover::read_chunk`, which
        // checks their records' lengths first (an upstream overflow).
        let mut reader = LinearReader::new_with_options(reader_options().with_emit_chunks(true));
        let mut dec = Decoder::new(shown);
        while let Some(event) = reader.next_event() {
            match event.map_err(|e| dec.mcap_err(one_line(e)))? {
                LinearReadEvent::ReadRequest(need) => {
                    let n = need.clamp(1, READ_BLOCK);
                    let buf = reader.insert(n);
                    let got = read_some(src, buf).map_err(|e| RecordingError::Io {
                        path: shown.to_owned(),
                        action: "cannot read",
                        detail: one_line(e),
                    })?;
                    reader.notify_read(got);
                }
                LinearReadEvent::Record {
                    opcode: recover::OP_CHUNK,
                    data,
                } => recover::read_chunk(&mut dec, data)?,
                LinearReadEvent::Record { opcode, data } => dec.record(opcode, data)?,
            }
        }
        dec.finish()
    }

    fn push(&mut self, ch: Channel, data: &[u8], path: &str) -> Result<(), RecordingError> {
        match ch {
            Channel::D2m2MeasuredJs => decode_into(&mut self.joint_states, ch, data, path),
            Channel::D2m2MeasuredCf => decode_into(&mut self.tip_wrenches, ch, data, path),
            Channel::D2m2ServoJf => decode_into(&mut self.torque_commands, ch, data, path),
            Channel::DavinciMeasuredCp => decode_into(&mut self.tracking_samples, ch, data, path),
            Channel::DavinciOperatingState => decode_into(&mut self.tracker_status, ch, data, path),
            Channel::HeartMeasuredCp => decode_into(&mut self.heart_truth, ch, data, path),
            Channel::HeartEstimate => decode_into(&mut self.heart_estimates, ch, data, path),
            Channel::ConsoleSetpointCp => decode_into(&mut self.console_commands, ch, data, path),
            Channel::ControllerOperatingState => {
                decode_into(&mut self.controller_states, ch, data, path)
            }
            Channel::Heartbeat(kind) => {
                let Some((_, v)) = self.heartbeats.iter_mut().find(|(k, _)| *k == kind) else {
                    return Ok(());
                };
                decode_into(v, ch, data, path)?;
                // The channel names the process: a heartbeat of another kind is invalid.
                if v.last().and_then(|h| h.kind()) != Some(kind) {
                    return Err(RecordingError::Message {
                        path: path.to_owned(),
                        topic: topic(ch),
                        index: v.len() - 1,
                        detail: "heartbeat of another process kind".into(),
                    });
                }
                Ok(())
            }
        }
    }

    /// The heartbeats of process `kind`.
    pub fn heartbeats_of(&self, kind: ProcessKind) -> &[Heartbeat] {
        self.heartbeats
            .iter()
            .find(|(k, _)| *k == kind)
            .map_or(&[], |(_, v)| v.as_slice())
    }

    /// Messages recorded on `channel`.
    pub fn count(&self, channel: Channel) -> usize {
        match channel {
            Channel::D2m2MeasuredJs => self.joint_states.len(),
            Channel::D2m2MeasuredCf => self.tip_wrenches.len(),
            Channel::D2m2ServoJf => self.torque_commands.len(),
            Channel::DavinciMeasuredCp => self.tracking_samples.len(),
            Channel::DavinciOperatingState => self.tracker_status.len(),
            Channel::HeartMeasuredCp => self.heart_truth.len(),
            Channel::HeartEstimate => self.heart_estimates.len(),
            Channel::ConsoleSetpointCp => self.console_commands.len(),
            Channel::ControllerOperatingState => self.controller_states.len(),
            Channel::Heartbeat(k) => self.heartbeats_of(k).len(),
        }
    }
}

/// Reads up to `buf.len()` bytes (fewer only at the end of the file).
fn read_some(src: &mut dyn Read, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut got = 0;
    while got < buf.len() {
        match src.read(&mut buf[got..]) {
            Ok(0) => break,
            Ok(n) => got += n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(got)
}

#[cfg(test)]
mod tests;
