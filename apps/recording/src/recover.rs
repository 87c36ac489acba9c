//! The recovering reader: everything up to the first damage, chunk by chunk.
//!
//! The file is walked record by record at its top level (chunks whole). A
//! chunk is decoded on its own, CRC checked before any of its messages is
//! looked at; its messages are kept only if all of them decode and pass the
//! checks the strict reader applies. The walk stops at the first record that
//! is incomplete (a torn tail), corrupt or invalid: everything before it is
//! the recovered recording, the rest is counted as discarded.

use crate::{Decoder, READ_BLOCK, Recording, RecordingError, one_line, read_some, reader_options};
use beatforce_ipc::Channel;
use mcap::sans_io::{LinearReadEvent, LinearReader};
use std::fs::File;
use std::io::Read;
use std::path::Path;

/// The opcode of an MCAP chunk record.
pub(crate) const OP_CHUNK: u8 = 0x06;
/// Bytes before a record's body: opcode (1) and length (8).
const RECORD_HEAD: u64 = 9;
/// The MCAP start magic's length.
const MAGIC_LEN: u64 = 8;

/// What [`Recording::read_recovered`] kept and what it dropped.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct RecoveryReport {
    /// The file is a finished recording, read to its end magic without a
    /// fault (then the strict [`Recording::read`] accepts it too).
    pub complete: bool,
    /// Chunks whose messages were kept.
    pub chunks_read: u64,
    /// Messages kept, every channel.
    pub messages_read: u64,
    /// Bytes from the start of the file to the end of the last record kept.
    pub bytes_read: u64,
    /// Bytes after that (the torn or damaged tail), not used.
    pub bytes_discarded: u64,
    /// Why reading stopped before the end (`None` when complete): the
    /// reader's one-line error, with the byte offset of the record.
    pub reason: Option<String>,
}

/// Per channel, how many messages a recording holds: a rollback point.
struct Mark(Vec<usize>);

impl Recording {
    fn mark(&self) -> Mark {
        Mark(Channel::ALL.iter().map(|c| self.count(*c)).collect())
    }

    fn rollback(&mut self, mark: &Mark) {
        for (c, n) in Channel::ALL.iter().zip(&mark.0) {
            match c {
                Channel::D2m2MeasuredJs => self.joint_states.truncate(*n),
                Channel::D2m2MeasuredCf => self.tip_wrenches.truncate(*n),
                Channel::D2m2ServoJf => self.torque_commands.truncate(*n),
                Channel::DavinciMeasuredCp => self.tracking_samples.truncate(*n),
                Channel::DavinciOperatingState => self.tracker_status.truncate(*n),
                Channel::HeartMeasuredCp => self.heart_truth.truncate(*n),
                Channel::HeartEstimate => self.heart_estimates.truncate(*n),
                Channel::ConsoleSetpointCp => self.console_commands.truncate(*n),
                Channel::ControllerOperatingState => self.controller_states.truncate(*n),
                Channel::Heartbeat(k) => {
                    if let Some((_, v)) = self.heartbeats.iter_mut().find(|(kk, _)| kk == k) {
                        v.truncate(*n);
                    }
                }
            }
        }
    }

    /// Messages on every channel.
    pub fn total_messages(&self) -> usize {
        Channel::ALL.iter().map(|c| self.count(*c)).sum()
    }

    /// Reads the recording at `path` — finished, unfinished (a `.partial`
    /// file of a killed recorder) or damaged — up to its last complete,
    /// valid chunk; never panics. Err only if the file cannot be opened or
    /// read, or nothing usable precedes the damage (not MCAP, no session
    /// metadata). Per channel, the messages returned are a prefix of the
    /// file's.
    pub fn read_recovered(path: &Path) -> Result<(Recording, RecoveryReport), RecordingError> {
        let shown = path.display().to_string();
        let io = |action: &'static str, e: std::io::Error| RecordingError::Io {
            path: shown.clone(),
            action,
            detail: one_line(e),
        };
        let mut file = File::open(path).map_err(|e| io("cannot open", e))?;
        let len = file.metadata().map_err(|e| io("cannot stat", e))?.len();
        recover_from(&mut file, len, &shown)
    }

    /// [`Self::read_recovered`] from memory (`shown` names it in errors).
    pub fn recover_from_bytes(
        bytes: &[u8],
        shown: &str,
    ) -> Result<(Recording, RecoveryReport), RecordingError> {
        recover_from(&mut std::io::Cursor::new(bytes), bytes.len() as u64, shown)
    }
}

/// Decodes one whole chunk record's `body` into `dec` (both readers). Its
/// records are first checked to lie inside it: the `mcap` crate's (0.26)
/// linear reader subtracts each record's length from what is left of an
/// uncompressed chunk unchecked (see
/// `beatforce_heart::mcap_io::check_chunk_records`).
pub(crate) fn read_chunk(dec: &mut Decoder<'_>, body: &[u8]) -> Result<(), RecordingError> {
    beatforce_heart::mcap_io::check_chunk_records(body).map_err(|e| dec.mcap_err(e))?;
    let mut head = [0u8; RECORD_HEAD as usize];
    head[0] = OP_CHUNK;
    head[1..].copy_from_slice(&(body.len() as u64).to_le_bytes());
    let mut src = (&head[..]).chain(body);
    let mut reader = LinearReader::new_with_options(
        reader_options()
            .with_skip_start_magic(true)
            .with_skip_end_magic(true)
            .with_emit_chunks(false),
    );
    while let Some(event) = reader.next_event() {
        match event.map_err(|e| dec.mcap_err(one_line(e)))? {
            LinearReadEvent::ReadRequest(need) => {
                let buf = reader.insert(need.clamp(1, READ_BLOCK));
                // Reading from memory cannot fail.
                let got = read_some(&mut src, buf).unwrap_or(0);
                reader.notify_read(got);
            }
            LinearReadEvent::Record { opcode, data } => dec.record(opcode, data)?,
        }
    }
    Ok(())
}

fn recover_from(
    src: &mut dyn Read,
    total_len: u64,
    shown: &str,
) -> Result<(Recording, RecoveryReport), RecordingError> {
    let mut top = LinearReader::new_with_options(reader_options().with_emit_chunks(true));
    let mut dec = Decoder::new(shown);
    let mut report = RecoveryReport::default();
    // Offset of the next record; the end of the last record kept.
    let mut cursor = MAGIC_LEN;
    let mut kept = 0u64;
    let mut stop: Option<String> = None;
    while let Some(event) = top.next_event() {
        let (opcode, data) = match event {
            Err(mcap::McapError::UnexpectedEof) if cursor == total_len => {
                stop = Some(format!(
                    "at byte {cursor}: the file ends here, unfinished (no summary, no end magic)"
                ));
                break;
            }
            Err(e) => {
                stop = Some(format!("at byte {cursor}: {}", one_line(e)));
                break;
            }
            Ok(LinearReadEvent::ReadRequest(need)) => {
                let buf = top.insert(need.clamp(1, READ_BLOCK));
                match read_some(src, buf) {
                    Ok(got) => top.notify_read(got),
                    Err(e) => {
                        return Err(RecordingError::Io {
                            path: shown.to_owned(),
                            action: "cannot read",
                            detail: one_line(e),
                        });
                    }
                }
                continue;
            }
            Ok(LinearReadEvent::Record { opcode, data }) => (opcode, data),
        };
        let end = cursor + RECORD_HEAD + data.len() as u64;
        let taken = if opcode == OP_CHUNK {
            let mark = dec.rec.mark();
            let r = read_chunk(&mut dec, data);
            if r.is_err() {
                dec.rec.rollback(&mark);
            } else {
                report.chunks_read += 1;
            }
            r
        } else {
            dec.record(opcode, data)
        };
        if let Err(e) = taken {
            let e = e.to_string();
            let detail = e.strip_prefix(&format!("{shown}: ")).unwrap_or(&e);
            stop = Some(format!("at byte {cursor}: {detail}"));
            break;
        }
        cursor = end;
        kept = end;
    }
    if stop.is_none() {
        // The reader ended cleanly: it read the end magic and nothing follows.
        kept = total_len;
        report.complete = true;
    }
    report.bytes_read = kept.min(total_len);
    report.bytes_discarded = total_len - report.bytes_read;
    report.messages_read = dec.rec.total_messages() as u64;
    if dec.meta.is_none() {
        return Err(RecordingError::Mcap {
            path: shown.to_owned(),
            detail: match stop {
                Some(reason) => format!("nothing to recover: {reason}"),
                None => format!("nothing to recover: no `{}` metadata", crate::META_NAME),
            },
        });
    }
    report.reason = stop;
    let rec = dec.finish()?;
    Ok((rec, report))
}
