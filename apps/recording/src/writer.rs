//! The writer: `FILE.partial`, complete chunks flushed as they close, a
//! background `fdatasync`, the summary and the rename on [`RecordingWriter::finish`].

use crate::{
    MESSAGE_ENCODING, META_NAME, RecordingError, SCHEMA_ENCODING, SessionMeta, one_line,
    partial_path, schema_of, topic, wire::Recorded,
};
use beatforce_ipc::{Channel, Heartbeat};
use mcap::records::{MessageHeader, Metadata};
use mcap::{Compression, WriteOptions};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::thread::JoinHandle;

/// Bytes of a message record besides its data: opcode (1), length (8),
/// channel id (2), sequence (4), log and publish time (8 + 8).
const MESSAGE_RECORD_OVERHEAD: u64 = 31;

/// When the writer closes a chunk and how it persists it (see the crate
/// docs, "Crash safety").
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WriterOptions {
    /// A chunk is closed and flushed once it holds this many messages
    /// (at least 1). Default 4096.
    pub chunk_max_messages: u64,
    /// ... or once its uncompressed records reach this many bytes (at least
    /// 1; at most [`MAX_CHUNK_BYTES`]). Default 1 MiB.
    pub chunk_max_bytes: u64,
    /// `fdatasync` the file after every flushed chunk, in a background
    /// thread (the writer never waits for the disk). Default true.
    pub sync_chunks: bool,
}

/// The largest chunk the writer makes (readers accept up to 64 MiB records).
pub const MAX_CHUNK_BYTES: u64 = 16 << 20;

impl Default for WriterOptions {
    fn default() -> Self {
        Self {
            chunk_max_messages: 4096,
            chunk_max_bytes: 1 << 20,
            sync_chunks: true,
        }
    }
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
    /// Message chunks written.
    pub chunks: u64,
}

/// `fdatasync` of the file on request, in its own thread. Requests made
/// while one is pending coalesce: the pending sync starts after them, so it
/// covers them.
struct Syncer {
    request: Option<mpsc::SyncSender<()>>,
    thread: Option<JoinHandle<std::io::Result<u64>>>,
}

impl Syncer {
    fn start(file: &File) -> std::io::Result<Self> {
        let file = file.try_clone()?;
        let (request, pending) = mpsc::sync_channel::<()>(1);
        let thread = std::thread::Builder::new()
            .name("recording-sync".into())
            .spawn(move || {
                let mut syncs = 0u64;
                for () in pending {
                    file.sync_data()?;
                    syncs += 1;
                }
                Ok(syncs)
            })?;
        Ok(Self {
            request: Some(request),
            thread: Some(thread),
        })
    }

    /// Asks for a sync of everything written so far; never blocks. A
    /// stopped thread (a failed sync) is reported by [`Self::stop`].
    fn request(&self) {
        if let Some(r) = &self.request {
            let _ = r.try_send(());
        }
    }

    /// Stops the thread once it has served every request: the number of
    /// syncs, or the first error.
    fn stop(&mut self) -> std::io::Result<u64> {
        drop(self.request.take());
        match self.thread.take() {
            Some(t) => t
                .join()
                .unwrap_or_else(|_| Err(std::io::Error::other("the sync thread panicked"))),
            None => Ok(0),
        }
    }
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
    options: WriterOptions,
    /// Messages and uncompressed bytes in the open chunk.
    open_messages: u64,
    open_bytes: u64,
    chunks: u64,
    syncer: Option<Syncer>,
    moved_aside: Option<PathBuf>,
}

/// Where a leftover `FILE.partial` is moved: `FILE.<n>.partial`, `n` ≥ 1.
pub fn aside_path(path: &Path, n: u32) -> PathBuf {
    let mut s = path.as_os_str().to_owned();
    s.push(format!(".{n}.partial"));
    PathBuf::from(s)
}

/// Moves `partial` to the first free [`aside_path`] of `path` without ever
/// replacing a file (a hard link, then the old name removed).
fn move_aside(path: &Path, partial: &Path) -> Result<PathBuf, RecordingError> {
    let io = |action: &'static str, e: std::io::Error| RecordingError::Io {
        path: partial.display().to_string(),
        action,
        detail: one_line(e),
    };
    for n in 1..=9999 {
        let aside = aside_path(path, n);
        match std::fs::hard_link(partial, &aside) {
            Ok(()) => {
                std::fs::remove_file(partial)
                    .map_err(|e| io("cannot move the leftover file aside", e))?;
                return Ok(aside);
            }
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(io("cannot move the leftover file aside", e)),
        }
    }
    Err(io(
        "cannot move the leftover file aside",
        std::io::Error::other("9999 earlier unfinished recordings are in the way"),
    ))
}

pub(crate) fn channel_index(channel: Channel) -> usize {
    // ALL holds every channel, so the search always succeeds.
    Channel::ALL
        .iter()
        .position(|c| *c == channel)
        .unwrap_or_default()
}

impl RecordingWriter {
    /// [`Self::create_with`] the default [`WriterOptions`].
    pub fn create(path: &Path, meta: &SessionMeta) -> Result<Self, RecordingError> {
        Self::create_with(path, meta, WriterOptions::default())
    }

    /// Creates `path.partial`, writes the header, every channel and schema
    /// and the session metadata, and flushes them to the file. A
    /// `path.partial` left by an earlier writer (a killed recorder) is never
    /// replaced: it is first moved to `path.<n>.partial` ([`aside_path`],
    /// the first free `n` ≥ 1; see [`Self::moved_aside`]).
    pub fn create_with(
        path: &Path,
        meta: &SessionMeta,
        options: WriterOptions,
    ) -> Result<Self, RecordingError> {
        let partial = partial_path(path);
        let shown = partial.display().to_string();
        let refuse = |detail: String| RecordingError::Io {
            path: shown.clone(),
            action: "bad writer options",
            detail,
        };
        if options.chunk_max_messages == 0 {
            return Err(refuse("chunk_max_messages is 0".into()));
        }
        if options.chunk_max_bytes == 0 || options.chunk_max_bytes > MAX_CHUNK_BYTES {
            return Err(refuse(format!(
                "chunk_max_bytes {} is outside [1, {MAX_CHUNK_BYTES}]",
                options.chunk_max_bytes
            )));
        }
        let meta_map = meta.to_map().map_err(|detail| RecordingError::Meta {
            path: shown.clone(),
            detail,
        })?;
        let moved_aside = if std::fs::symlink_metadata(&partial).is_ok() {
            Some(move_aside(path, &partial)?)
        } else {
            None
        };
        let io = |action: &'static str, e: std::io::Error| RecordingError::Io {
            path: shown.clone(),
            action,
            detail: one_line(e),
        };
        let file = File::options()
            .write(true)
            .create_new(true)
            .open(&partial)
            .map_err(|e| io("cannot create", e))?;
        let syncer = if options.sync_chunks {
            Some(Syncer::start(&file).map_err(|e| io("cannot start the sync thread", e))?)
        } else {
            None
        };
        let mcap_err = |e: mcap::McapError| RecordingError::Mcap {
            path: shown.clone(),
            detail: one_line(e),
        };
        let mut writer = WriteOptions::new()
            .compression(Some(Compression::Zstd))
            .compression_threads(0)
            .profile("beatforce")
            // Chunks are assembled in memory and written whole when they
            // close: the file never holds a chunk header with placeholder
            // lengths. This writer decides when a chunk closes (no size
            // target inside mcap).
            .disable_seeking(true)
            .chunk_size(None)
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
                metadata: meta_map,
            })
            .map_err(mcap_err)?;
        writer.flush().map_err(mcap_err)?;
        let w = Self {
            path: path.to_owned(),
            partial,
            shown,
            writer,
            channels,
            buf: Vec::with_capacity(512),
            options,
            open_messages: 0,
            open_bytes: 0,
            chunks: 0,
            syncer,
            moved_aside,
        };
        w.request_sync();
        Ok(w)
    }

    /// Where [`Self::create_with`] moved a leftover `FILE.partial`, if it
    /// found one.
    pub fn moved_aside(&self) -> Option<&Path> {
        self.moved_aside.as_deref()
    }

    /// The file being written (`FILE.partial`).
    pub fn partial_path(&self) -> &Path {
        &self.partial
    }

    /// Writes `msg` on `channel` into the open chunk; closes and flushes the
    /// chunk once it reaches [`WriterOptions::chunk_max_messages`] or
    /// [`WriterOptions::chunk_max_bytes`]. Refused
    /// ([`RecordingError::Refused`], nothing written, the writer still
    /// usable) if `T` is not the channel's payload type, the content fails
    /// the channel's bounds, or a heartbeat names another process kind than
    /// its channel. Any other error is an I/O or MCAP failure: the file is
    /// then unusable.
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
        if let (Channel::Heartbeat(kind), Some(hb)) = (
            channel,
            (&msg as &dyn std::any::Any).downcast_ref::<Heartbeat>(),
        ) && hb.kind() != Some(kind)
        {
            return Err(refused("heartbeat of another process kind".into()));
        }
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
        self.open_messages += 1;
        self.open_bytes += MESSAGE_RECORD_OVERHEAD + self.buf.len() as u64;
        if self.open_messages >= self.options.chunk_max_messages
            || self.open_bytes >= self.options.chunk_max_bytes
        {
            self.flush()?;
        }
        Ok(())
    }

    /// Closes the open chunk (if it holds any message), writes it and its
    /// message indexes to the file (one `write(2)` each, nothing held in
    /// this process) and asks the sync thread for an `fdatasync`. After it
    /// returns, a kill of this process leaves every message written so far
    /// readable by [`crate::Recording::read_recovered`].
    pub fn flush(&mut self) -> Result<(), RecordingError> {
        if self.open_messages == 0 {
            return Ok(());
        }
        self.writer.flush().map_err(|e| RecordingError::Mcap {
            path: self.shown.clone(),
            detail: one_line(e),
        })?;
        self.open_messages = 0;
        self.open_bytes = 0;
        self.chunks += 1;
        self.request_sync();
        Ok(())
    }

    fn request_sync(&self) {
        if let Some(s) = &self.syncer {
            s.request();
        }
    }

    /// Messages written so far on `channel`.
    pub fn count(&self, channel: Channel) -> u64 {
        self.channels[channel_index(channel)].2
    }

    /// Messages written into the open chunk, not yet in the file.
    pub fn unflushed(&self) -> u64 {
        self.open_messages
    }

    /// Message chunks written to the file so far.
    pub fn chunks(&self) -> u64 {
        self.chunks
    }

    /// Closes the last chunk, writes the summary and end magic, syncs the
    /// file and renames `FILE.partial` to `FILE` (replacing a `FILE` that
    /// exists).
    pub fn finish(mut self) -> Result<RecordingSummary, RecordingError> {
        self.flush()?;
        let shown = self.shown.clone();
        let io = |action: &'static str, e: std::io::Error| RecordingError::Io {
            path: shown.clone(),
            action,
            detail: one_line(e),
        };
        if let Some(mut s) = self.syncer.take() {
            s.stop().map_err(|e| io("cannot sync", e))?;
        }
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
            chunks: self.chunks,
        })
    }
}
