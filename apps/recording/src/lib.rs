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
//! * Chunked, zstd, chunk CRCs, message indexes and a summary.
//!
//! ## Invariants
//!
//! * **Never a file that claims to be complete when it is not**:
//!   [`RecordingWriter::create`] writes to `FILE.partial` and
//!   [`RecordingWriter::finish`] renames it to `FILE` only once the MCAP
//!   summary and end magic are written and the file is synced.
//! * **Only valid messages in, only valid messages out**: the writer refuses
//!   a message that is not the channel's type or that fails
//!   `Message::check_content(&channel.bounds())`; the reader applies the
//!   same check to every decoded message and rejects the file otherwise.
//! * **No partial results, no panics**: [`Recording::read`] reads the whole
//!   file (CRCs checked, the end magic required) before it returns anything;
//!   a truncated or corrupt file, a bad message, a missing metadata record is
//!   a typed [`RecordingError`], one line, naming the file (and for a message
//!   its topic and index on that topic).
//! * Per channel, messages are returned in file order, which is the order
//!   the recorder received them (per publisher: sequence order).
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
//! let summary = w.finish().unwrap();
//! assert_eq!(summary.recorded["d2m2/measured_cf"], 1);
//!
//! let rec = Recording::read(&path).unwrap();
//! assert_eq!(rec.meta, meta);
//! assert_eq!(rec.tip_wrenches, vec![cf]);
//! ```

mod meta;
mod wire;

pub use meta::{RecordedDesiredForce, RecordedHeartFeed, SessionMeta};
pub use wire::Recorded;

use beatforce_ipc::{
    Channel, ConsoleCommand, ControllerState, HeartEstimate, HeartTruth, Heartbeat, JointState,
    JointTorqueCommand, ProcessKind, TipWrench, TrackerStatus, TrackingSample,
};
use mcap::records::{MessageHeader, Metadata, Record};
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
use mcap::{Compression, WriteOptions};
use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::{BufWriter, Read};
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

/// What [`RecordingWriter::finish`] wrote.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecordingSummary {
    /// The final path.
    pub path: PathBuf,
    /// Messages written per channel name (every channel, zeros included).
    pub recorded: BTreeMap<String, u64>,
    /// File size, bytes.
    pub bytes: u64,
}

/// Writes one session recording (see the crate docs).
pub struct RecordingWriter {
    path: PathBuf,
    partial: PathBuf,
    shown: String,
    writer: mcap::Writer<BufWriter<File>>,
    /// MCAP channel id and count, in [`Channel::ALL`] order.
    channels: Vec<(Channel, u16, u64)>,
    buf: Vec<u8>,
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

fn channel_index(channel: Channel) -> usize {
    // ALL holds every channel, so the search always succeeds.
    Channel::ALL
        .iter()
        .position(|c| *c == channel)
        .unwrap_or_default()
}

impl RecordingWriter {
    /// Creates `path.partial` (replacing one left over), writes the header,
    /// every channel and schema, and the session metadata.
    pub fn create(path: &Path, meta: &SessionMeta) -> Result<Self, RecordingError> {
        let partial = partial_path(path);
        let shown = partial.display().to_string();
        let file = File::create(&partial).map_err(|e| RecordingError::Io {
            path: shown.clone(),
            action: "cannot create",
            detail: one_line(e),
        })?;
        let mcap_err = |e: mcap::McapError| RecordingError::Mcap {
            path: shown.clone(),
            detail: one_line(e),
        };
        let mut writer = WriteOptions::new()
            .compression(Some(Compression::Zstd))
            .compression_threads(0)
            .profile("beatforce")
            .create(BufWriter::with_capacity(1 << 16, file))
            .map_err(mcap_err)?;
        let mut channels = Vec::with_capacity(Channel::ALL.len());
        for channel in Channel::ALL {
            let (name, schema) = schema_of(channel);
            let schema_id = writer
                .add_schema(name, SCHEMA_ENCODING, schema.as_bytes())
                .map_err(mcap_err)?;
            let id = writer
                .add_channel(
                    schema_id,
                    &topic(channel),
                    MESSAGE_ENCODING,
                    &BTreeMap::new(),
                )
                .map_err(mcap_err)?;
            channels.push((channel, id, 0));
        }
        writer
            .write_metadata(&Metadata {
                name: META_NAME.to_owned(),
                metadata: meta.to_map().map_err(|detail| RecordingError::Meta {
                    path: shown.clone(),
                    detail,
                })?,
            })
            .map_err(mcap_err)?;
        Ok(Self {
            path: path.to_owned(),
            partial,
            shown,
            writer,
            channels,
            buf: Vec::with_capacity(512),
        })
    }

    /// Writes `msg` on `channel`. Refused (nothing written) if `T` is not
    /// the channel's payload type or the content fails the channel's
    /// bounds; an I/O failure is an error too (the file is then unusable).
    pub fn write<T: Recorded>(&mut self, channel: Channel, msg: &T) -> Result<(), RecordingError> {
        let refused = |detail: String| RecordingError::Refused {
            path: self.shown.clone(),
            topic: topic(channel),
            detail,
        };
        if T::TYPE_NAME != channel.payload_type_name() {
            return Err(refused(format!(
                "a {} is not a {}",
                T::TYPE_NAME,
                channel.payload_type_name()
            )));
        }
        let msg = msg.normalized();
        msg.check_content(&channel.bounds())
            .map_err(|r| refused(format!("content check failed: {r}")))?;
        self.buf.clear();
        msg.encode(&mut self.buf)
            .map_err(|e| refused(format!("cannot encode: {e}")))?;
        let slot = &mut self.channels[channel_index(channel)];
        let stamp = msg.stamp();
        self.writer
            .write_to_known_channel(
                &MessageHeader {
                    channel_id: slot.1,
                    sequence: stamp.seq as u32,
                    log_time: stamp.capture_ns,
                    publish_time: stamp.capture_ns,
                },
                &self.buf,
            )
            .map_err(|e| RecordingError::Mcap {
                path: self.shown.clone(),
                detail: one_line(e),
            })?;
        slot.2 += 1;
        Ok(())
    }

    /// Messages written so far on `channel`.
    pub fn count(&self, channel: Channel) -> u64 {
        self.channels[channel_index(channel)].2
    }

    /// Writes the summary and end magic, syncs the file and renames
    /// `FILE.partial` to `FILE`.
    pub fn finish(mut self) -> Result<RecordingSummary, RecordingError> {
        let shown = self.shown.clone();
        let io = |action: &'static str, e: std::io::Error| RecordingError::Io {
            path: shown.clone(),
            action,
            detail: one_line(e),
        };
        self.writer.finish().map_err(|e| RecordingError::Mcap {
            path: shown.clone(),
            detail: one_line(e),
        })?;
        let recorded = self
            .channels
            .iter()
            .map(|(c, _, n)| (c.name().to_owned(), *n))
            .collect();
        let file = self
            .writer
            .into_inner()
            .into_inner()
            .map_err(|e| io("cannot write", e.into_error()))?;
        file.sync_all().map_err(|e| io("cannot sync", e))?;
        let bytes = file.metadata().map_err(|e| io("cannot stat", e))?.len();
        drop(file);
        std::fs::rename(&self.partial, &self.path).map_err(|e| RecordingError::Io {
            path: self.path.display().to_string(),
            action: "cannot rename the finished .partial file",
            detail: one_line(e),
        })?;
        Ok(RecordingSummary {
            path: self.path,
            recorded,
            bytes,
        })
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
        let mcap_err = |detail: String| RecordingError::Mcap {
            path: shown.to_owned(),
            detail,
        };
        let options = LinearReaderOptions::default()
            .with_prevalidate_chunk_crcs(true)
            .with_validate_data_section_crc(true)
            .with_validate_summary_section_crc(true)
            .with_check_finishes_after_end_magic(true)
            .with_record_length_limit(MAX_RECORD_BYTES);
        let mut reader = LinearReader::new_with_options(options.with_emit_chunks(false));
        let by_topic: HashMap<String, Channel> =
            Channel::ALL.iter().map(|c| (topic(*c), *c)).collect();
        // MCAP channel id → our channel (None: a topic of no concern).
        let mut ids: HashMap<u16, Option<Channel>> = HashMap::new();
        let mut schemas: HashMap<u16, String> = HashMap::new();
        let mut rec = Recording {
            heartbeats: ProcessKind::ALL.iter().map(|k| (*k, Vec::new())).collect(),
            ..Recording::default()
        };
        let mut meta = None;
        while let Some(event) = reader.next_event() {
            let (opcode, data) = match event.map_err(|e| mcap_err(one_line(e)))? {
                LinearReadEvent::ReadRequest(need) => {
                    let n = need.clamp(1, READ_BLOCK);
                    let buf = reader.insert(n);
                    let got = read_some(src, buf).map_err(|e| RecordingError::Io {
                        path: shown.to_owned(),
                        action: "cannot read",
                        detail: one_line(e),
                    })?;
                    reader.notify_read(got);
                    continue;
                }
                LinearReadEvent::Record { opcode, data } => (opcode, data),
            };
            match mcap::parse_record(opcode, data).map_err(|e| mcap_err(one_line(e)))? {
                Record::Schema { header, .. } => {
                    schemas.insert(header.id, header.name);
                }
                Record::Channel(c) => {
                    let ours = by_topic.get(&c.topic).copied();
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
                        match schemas.get(&c.schema_id) {
                            Some(name) if name == want => {}
                            found => {
                                return Err(chan_err(format!(
                                    "schema {found:?}, expected `{want}`"
                                )));
                            }
                        }
                    }
                    if ids.insert(c.id, ours).is_some_and(|old| old != ours) {
                        return Err(mcap_err(format!("channel id {} defined twice", c.id)));
                    }
                }
                Record::Message { header, data } => {
                    let ch = match ids.get(&header.channel_id) {
                        Some(Some(ch)) => *ch,
                        Some(None) => continue,
                        None => {
                            return Err(mcap_err(format!(
                                "a message on undefined channel id {}",
                                header.channel_id
                            )));
                        }
                    };
                    rec.push(ch, &data, shown)?;
                }
                Record::Metadata(m) if m.name == META_NAME => {
                    if meta.is_some() {
                        return Err(RecordingError::Meta {
                            path: shown.to_owned(),
                            detail: "found twice".into(),
                        });
                    }
                    meta = Some(SessionMeta::from_map(&m.metadata).map_err(|detail| {
                        RecordingError::Meta {
                            path: shown.to_owned(),
                            detail,
                        }
                    })?);
                }
                _ => {}
            }
        }
        rec.meta = meta.ok_or_else(|| RecordingError::Meta {
            path: shown.to_owned(),
            detail: "missing".into(),
        })?;
        Ok(rec)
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
