//! The MCAP layout of heart-point tracks, plottable in Foxglove as is.
//!
//! - One topic, [`TOPIC`] = `/heart/point`, one message per sample.
//! - Schema name [`SCHEMA_NAME`] = `beatforce.HeartPoint`, schema encoding
//!   `jsonschema`, schema data [`JSON_SCHEMA`]: an object with the required
//!   numbers `t_s` (time, s), `x_m`, `y_m`, `z_m` (position, m).
//! - Message encoding `json`, for instance
//!   `{"t_s":0.04,"x_m":0.0055782,"y_m":-0.0055227,"z_m":0.0431988}`.
//!   Numbers are written in the shortest form that reads back to the same
//!   `f64`, so a CSV → MCAP → CSV round trip is exact.
//! - `log_time` = `publish_time` = `t_s` in nanoseconds from epoch 0 (the
//!   recording's own time origin, not wall-clock time), rounded; `sequence`
//!   = sample index. `t_s` in the message is authoritative on reading.
//! - Chunked (default 1 MiB), zstd, with chunk CRCs, message indexes and a
//!   summary, written single-threaded so the bytes are reproducible.
//!
//! Reading accepts other topics in the same file (ignored) and extra
//! fields in a message (ignored), and rejects, with a typed
//! [`TrackError`] and no partial result: a file that is not MCAP, corrupt
//! (a bad chunk, data-section or summary CRC, bad records, bytes after the
//! end magic, a record or chunk over 64 MiB) or truncated (anywhere: the end
//! magic is required); no message on the topic; a message encoding other than
//! `json`; a message that is not the JSON object above; and values that fail
//! the track's own checks (finite, strictly increasing time, ≥ 20 samples,
//! ≥ 20 Hz).

use crate::track::{HeartTrack, TrackError};
use mcap::records::{MessageHeader, Record, op};
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
use mcap::{Compression, WriteOptions};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::Cursor;

/// The topic of heart-point messages.
pub const TOPIC: &str = "/heart/point";
/// The schema's name.
pub const SCHEMA_NAME: &str = "beatforce.HeartPoint";
/// The schema encoding (Foxglove's well-known JSON Schema encoding).
pub const SCHEMA_ENCODING: &str = "jsonschema";
/// The message encoding.
pub const MESSAGE_ENCODING: &str = "json";
/// The JSON Schema of one message.
pub const JSON_SCHEMA: &str = r#"{
  "title": "beatforce.HeartPoint",
  "description": "Position of the tracked heart point at one instant (SI units).",
  "type": "object",
  "properties": {
    "t_s": { "type": "number", "description": "time from the start of the recording, s" },
    "x_m": { "type": "number", "description": "position x, m" },
    "y_m": { "type": "number", "description": "position y, m" },
    "z_m": { "type": "number", "description": "position z, m" }
  },
  "required": ["t_s", "x_m", "y_m", "z_m"]
}"#;

/// Largest time MCAP can carry as nanoseconds in a `u64`, s (rounded down;
/// about 584 years).
const MAX_TIME_S: f64 = 1.8e10;
/// Largest record, and largest chunk compressed or not, the reader accepts,
/// bytes (the writer's chunks are 1 MiB): a guard against corrupt lengths
/// asking for absurd allocations.
const MAX_RECORD_BYTES: usize = 64 << 20;

#[derive(Serialize, Deserialize)]
struct HeartPoint {
    t_s: f64,
    x_m: f64,
    y_m: f64,
    z_m: f64,
}

fn mcap_error(e: mcap::McapError) -> TrackError {
    TrackError::Mcap(e.to_string().replace('\n', " "))
}

/// Encodes a track (see the module docs).
pub(crate) fn write(track: &HeartTrack) -> Result<Vec<u8>, TrackError> {
    let mut log_times_ns = Vec::with_capacity(track.len());
    for (index, &t) in track.t_s().iter().enumerate() {
        if !(0.0..=MAX_TIME_S).contains(&t) {
            return Err(TrackError::TimeOutOfRange { index, t });
        }
        log_times_ns.push((t * 1e9).round() as u64);
    }
    let mut writer = WriteOptions::new()
        .compression(Some(Compression::Zstd))
        .compression_threads(0)
        .create(Cursor::new(Vec::new()))
        .map_err(mcap_error)?;
    let schema_id = writer
        .add_schema(SCHEMA_NAME, SCHEMA_ENCODING, JSON_SCHEMA.as_bytes())
        .map_err(mcap_error)?;
    let channel_id = writer
        .add_channel(schema_id, TOPIC, MESSAGE_ENCODING, &BTreeMap::new())
        .map_err(mcap_error)?;
    let mut data = Vec::with_capacity(128);
    for (i, (p, &log_time)) in track.position_m().iter().zip(&log_times_ns).enumerate() {
        data.clear();
        let point = HeartPoint {
            t_s: track.t_s()[i],
            x_m: p.x,
            y_m: p.y,
            z_m: p.z,
        };
        serde_json::to_writer(&mut data, &point)
            .map_err(|e| TrackError::Mcap(format!("cannot encode sample {i}: {e}")))?;
        writer
            .write_to_known_channel(
                &MessageHeader {
                    channel_id,
                    sequence: i as u32,
                    log_time,
                    publish_time: log_time,
                },
                &data,
            )
            .map_err(mcap_error)?;
    }
    writer.finish().map_err(mcap_error)?;
    Ok(writer.into_inner().into_inner())
}

/// Decodes and validates a track (see the module docs).
pub(crate) fn read(bytes: &[u8]) -> Result<HeartTrack, TrackError> {
    // Every chunk is decompressed whole and its CRC checked before any of
    // its records is used, the data and summary sections' CRCs are checked,
    // nothing may follow the end magic, and no record or chunk may exceed
    // MAX_RECORD_BYTES, nor a string its record: corrupt lengths cannot ask
    // for absurd allocations.
    let options = LinearReaderOptions::default()
        .with_prevalidate_chunk_crcs(true)
        .with_validate_data_section_crc(true)
        .with_validate_summary_section_crc(true)
        .with_check_finishes_after_end_magic(true)
        .with_record_length_limit(MAX_RECORD_BYTES)
        .with_emit_chunks(false);
    check_uncompressed_chunks(bytes).map_err(TrackError::Mcap)?;
    let mut reader = LinearReader::new_with_options(options);
    let mut rest = bytes;
    // MCAP channel id -> whether it is the heart topic.
    let mut channels: BTreeMap<u16, bool> = BTreeMap::new();
    let mut t_s = Vec::new();
    let mut position_m = Vec::new();
    // The reader reports truncation and a bad end magic after the last
    // record: nothing is returned before it has read to the end.
    while let Some(event) = reader.next_event() {
        let (opcode, data) = match event.map_err(mcap_error)? {
            LinearReadEvent::ReadRequest(need) => {
                let n = need.min(rest.len());
                reader.insert(n).copy_from_slice(&rest[..n]);
                reader.notify_read(n);
                rest = &rest[n..];
                continue;
            }
            LinearReadEvent::Record { opcode, data } => (opcode, data),
        };
        check_record_lengths(opcode, data).map_err(TrackError::Mcap)?;
        match mcap::parse_record(opcode, data).map_err(mcap_error)? {
            Record::Channel(channel) => {
                let ours = channel.topic == TOPIC;
                if ours && channel.message_encoding != MESSAGE_ENCODING {
                    return Err(TrackError::Encoding {
                        topic: TOPIC,
                        found: channel.message_encoding,
                    });
                }
                if channels.insert(channel.id, ours).is_some_and(|o| o != ours) {
                    return Err(TrackError::Mcap(format!(
                        "channel id {} defined twice",
                        channel.id
                    )));
                }
            }
            Record::Message { header, data } => {
                match channels.get(&header.channel_id) {
                    Some(true) => {}
                    Some(false) => continue,
                    None => {
                        return Err(TrackError::Mcap(format!(
                            "a message on undefined channel id {}",
                            header.channel_id
                        )));
                    }
                }
                let index = t_s.len();
                let point: HeartPoint =
                    serde_json::from_slice(&data).map_err(|e| TrackError::Message {
                        index,
                        topic: TOPIC,
                        message: e.to_string(),
                    })?;
                t_s.push(point.t_s);
                position_m.push(Vector3::new(point.x_m, point.y_m, point.z_m));
            }
            _ => {}
        }
    }
    if t_s.is_empty() {
        return Err(TrackError::MissingTopic { topic: TOPIC });
    }
    HeartTrack::new(t_s, position_m)
}

/// Checks that every length-prefixed string (and string map) of the MCAP
/// record `body` with `opcode` lies inside the record, so that
/// [`mcap::parse_record`] may be called on it. The `mcap` crate (0.26)
/// reserves a string's declared length before reading it: a corrupt length
/// in a record of a few bytes asked for up to 4 GiB (found by
/// `fuzz/fuzz_targets/heart_mcap.rs`). Every MCAP reader of beatforce runs
/// this on each record first. Layouts: the MCAP specification's records.
pub fn check_record_lengths(opcode: u8, body: &[u8]) -> Result<(), String> {
    let mut walk = Walk { opcode, rest: body };
    match opcode {
        op::HEADER => {
            walk.string()?;
            walk.string()
        }
        op::SCHEMA => {
            walk.skip(2)?; // id
            walk.string()?; // name
            walk.string() // encoding (the data's own length is checked by mcap)
        }
        op::CHANNEL => {
            walk.skip(4)?; // id, schema id
            walk.string()?; // topic
            walk.string()?; // message encoding
            walk.string_map()
        }
        op::CHUNK => {
            walk.skip(28)?; // start, end, uncompressed size, CRC
            walk.string() // compression
        }
        op::CHUNK_INDEX => {
            walk.skip(32)?; // start, end, chunk offset, chunk length
            let n = walk.length()?;
            walk.skip(n)?; // message index offsets
            walk.skip(8)?; // message index length
            walk.string() // compression
        }
        op::ATTACHMENT => {
            walk.skip(16)?; // log time, create time
            walk.string()?; // name
            walk.string()?; // media type
            // The data and the CRC after it: mcap (0.26) slices the CRC's 4
            // bytes off the record's end before it checks the data's
            // length, a panic when fewer than 4 bytes follow the length
            // (found by `fuzz/fuzz_targets/recording_mcap.rs`).
            let n = walk.length_u64()?;
            walk.skip(n)?; // data
            walk.skip(4) // CRC
        }
        op::ATTACHMENT_INDEX => {
            walk.skip(40)?; // offset, length, log time, create time, size
            walk.string()?;
            walk.string()
        }
        op::METADATA => {
            walk.string()?; // name
            walk.string_map()
        }
        op::METADATA_INDEX => {
            walk.skip(16)?; // offset, length
            walk.string() // name
        }
        _ => Ok(()),
    }
}

/// Checks that the records of every uncompressed chunk of the MCAP file
/// `bytes` lie inside the chunk. The `mcap` crate's (0.26) linear reader
/// subtracts a chunk record's length from what is left of the chunk without
/// checking it (an overflow: a panic where overflow checks are on, a
/// wrapped count in the product's release build; found by
/// `fuzz/fuzz_targets/heart_mcap.rs`). Compressed chunks are not affected;
/// damage elsewhere is left to the reader, which reports it.
pub fn check_uncompressed_chunks(bytes: &[u8]) -> Result<(), String> {
    let mut at = 8; // the magic
    while let Some((&opcode, len)) = bytes.get(at..at + 9).and_then(|h| h.split_first()) {
        let len = u64::from_le_bytes(len.try_into().expect("8 bytes"));
        let start = at + 9;
        let end = usize::try_from(len)
            .ok()
            .and_then(|n| start.checked_add(n))
            .unwrap_or(usize::MAX);
        // The reader works through a chunk as its bytes arrive: a truncated
        // chunk is checked as far as it goes.
        let body = &bytes[start.min(bytes.len())..end.min(bytes.len())];
        match opcode {
            op::FOOTER => return Ok(()),
            op::CHUNK => check_chunk_records(body)?,
            _ => {}
        }
        if end > bytes.len() {
            return Ok(()); // truncated: the reader says so
        }
        at = end;
    }
    Ok(())
}

/// [`check_uncompressed_chunks`] for one chunk record's `body` (after its
/// opcode and length): for a reader that streams the file and holds one
/// chunk at a time (the session reader), called before the chunk's records
/// are read.
pub fn check_chunk_records(body: &[u8]) -> Result<(), String> {
    let mut walk = Walk {
        opcode: op::CHUNK,
        rest: body,
    };
    walk.skip(28)?; // start, end, uncompressed size, CRC
    let n = walk.length()?;
    let compressed = !walk.rest.get(..n).is_some_and(<[u8]>::is_empty);
    walk.skip(n)?;
    let Some((size, records)) = walk.rest.split_first_chunk::<8>() else {
        return Err("record 0x06: truncated".to_owned());
    };
    if compressed {
        return Ok(());
    }
    let size = usize::try_from(u64::from_le_bytes(*size)).unwrap_or(usize::MAX);
    let mut records = &records[..size.min(records.len())];
    while !records.is_empty() {
        let overrun = || "record 0x06: a record of the uncompressed chunk overruns it".to_owned();
        let (head, rest) = records.split_first_chunk::<9>().ok_or_else(overrun)?;
        let len = u64::from_le_bytes(head[1..].try_into().expect("8 bytes"));
        let len = usize::try_from(len)
            .ok()
            .filter(|&l| l <= rest.len())
            .ok_or_else(overrun)?;
        records = &rest[len..];
    }
    Ok(())
}

/// The unread part of a record, for [`check_record_lengths`].
struct Walk<'a> {
    opcode: u8,
    rest: &'a [u8],
}

impl Walk<'_> {
    fn skip(&mut self, n: usize) -> Result<(), String> {
        if n > self.rest.len() {
            return Err(format!(
                "record 0x{:02x}: a field of {n} bytes overruns the record ({} bytes left)",
                self.opcode,
                self.rest.len()
            ));
        }
        self.rest = &self.rest[n..];
        Ok(())
    }

    fn length(&mut self) -> Result<usize, String> {
        let Some((n, rest)) = self.rest.split_first_chunk::<4>() else {
            return Err(format!("record 0x{:02x}: truncated", self.opcode));
        };
        self.rest = rest;
        Ok(u32::from_le_bytes(*n) as usize)
    }

    fn length_u64(&mut self) -> Result<usize, String> {
        let Some((n, rest)) = self.rest.split_first_chunk::<8>() else {
            return Err(format!("record 0x{:02x}: truncated", self.opcode));
        };
        self.rest = rest;
        Ok(usize::try_from(u64::from_le_bytes(*n)).unwrap_or(usize::MAX))
    }

    fn string(&mut self) -> Result<(), String> {
        let n = self.length()?;
        self.skip(n)
    }

    fn string_map(&mut self) -> Result<(), String> {
        let n = self.length()?;
        let map = self.rest.get(..n).ok_or_else(|| {
            format!(
                "record 0x{:02x}: a map of {n} bytes overruns the record",
                self.opcode
            )
        })?;
        let mut entries = Walk {
            opcode: self.opcode,
            rest: map,
        };
        while !entries.rest.is_empty() {
            entries.string()?;
            entries.string()?;
        }
        self.rest = &self.rest[n..];
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::track::tests::track;
    use proptest::prelude::*;

    #[test]
    fn round_trips_exactly_through_csv_and_mcap() {
        let original = track(300);
        let mcap = original.to_mcap().unwrap();
        let back = HeartTrack::from_mcap(&mcap).unwrap();
        assert_eq!(back, original);
        assert_eq!(back.to_csv(), original.to_csv());
        // Reproducible bytes.
        assert_eq!(original.to_mcap().unwrap(), mcap);
        // Awkward doubles survive too.
        let t: Vec<f64> = (0..25)
            .map(|i| 0.04 * i as f64 + 1e-17 * i as f64)
            .collect();
        let p: Vec<Vector3<f64>> = (0..25)
            .map(|i| Vector3::new(0.1 + 0.2 * i as f64, 1.0 / 3.0, -5e-324 * i as f64))
            .collect();
        let odd = HeartTrack::new(t, p).unwrap();
        assert_eq!(HeartTrack::from_mcap(&odd.to_mcap().unwrap()).unwrap(), odd);
    }

    #[test]
    fn writes_the_documented_layout() {
        let mcap = track(30).to_mcap().unwrap();
        let messages: Vec<_> = mcap::MessageStream::new(&mcap)
            .unwrap()
            .map(Result::unwrap)
            .collect();
        assert_eq!(messages.len(), 30);
        let m = &messages[2];
        assert_eq!(m.channel.topic, "/heart/point");
        assert_eq!(m.channel.message_encoding, "json");
        let schema = m.channel.schema.as_ref().unwrap();
        assert_eq!(schema.encoding, "jsonschema");
        assert_eq!(schema.name, "beatforce.HeartPoint");
        let parsed: serde_json::Value = serde_json::from_slice(&schema.data).unwrap();
        assert_eq!(parsed["required"].as_array().unwrap().len(), 4);
        assert_eq!(m.log_time, 80_000_000);
        assert_eq!(m.publish_time, m.log_time);
        assert_eq!(m.sequence, 2);
        let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
        assert_eq!(v["t_s"], 0.08);
    }

    #[test]
    fn rejects_negative_times_on_writing() {
        let t: Vec<f64> = (0..25).map(|i| -0.5 + 0.04 * i as f64).collect();
        let tr = HeartTrack::new(t, vec![Vector3::zeros(); 25]).unwrap();
        assert!(matches!(
            tr.to_mcap().unwrap_err(),
            TrackError::TimeOutOfRange { index: 0, .. }
        ));
    }

    #[test]
    fn every_truncation_is_an_error() {
        let mcap = track(200).to_mcap().unwrap();
        let n = mcap.len();
        let mut cuts: Vec<usize> = (0..n).step_by(7).collect();
        cuts.extend([1, 8, 9, n / 2, n - 9, n - 8, n - 1]);
        for cut in cuts {
            let err = HeartTrack::from_mcap(&mcap[..cut]).unwrap_err();
            assert!(
                matches!(err, TrackError::Mcap(_)),
                "cut at {cut}/{n}: {err}"
            );
        }
    }

    #[test]
    fn a_string_longer_than_its_record_is_refused_before_any_allocation() {
        // Found by fuzz/fuzz_targets/heart_mcap.rs: a 17-byte header record
        // declaring a 4 GiB profile string made the mcap crate reserve 4 GiB.
        let mut bytes = b"\x89MCAP0\r\n".to_vec();
        bytes.push(op::HEADER);
        bytes.extend_from_slice(&8u64.to_le_bytes());
        bytes.extend_from_slice(&u32::MAX.to_le_bytes());
        bytes.extend_from_slice(b"abcd");
        bytes.extend_from_slice(b"\x89MCAP0\r\n");
        let err = HeartTrack::from_mcap(&bytes).unwrap_err();
        assert_eq!(
            err.to_string(),
            "not a readable MCAP file: record 0x01: a field of 4294967295 bytes overruns the record (4 bytes left)"
        );
        // Records with strings: whole, they pass; cut anywhere, they fail.
        let records: [(u8, &[u8]); 4] = [
            (
                op::CHANNEL,
                b"\x01\x00\x01\x00\x01\x00\x00\x00a\x01\x00\x00\x00j\
                  \x0a\x00\x00\x00\x01\x00\x00\x00k\x01\x00\x00\x00v",
            ),
            (op::METADATA, b"\x01\x00\x00\x00m\x00\x00\x00\x00"),
            (op::CHUNK_INDEX, &[0u8; 48]),
            (op::ATTACHMENT_INDEX, &[0u8; 48]),
        ];
        for (opcode, body) in records {
            assert_eq!(check_record_lengths(opcode, body), Ok(()), "{opcode}");
            for cut in 0..body.len() {
                assert!(
                    check_record_lengths(opcode, &body[..cut]).is_err(),
                    "{opcode} cut at {cut}"
                );
            }
        }
    }

    #[test]
    fn an_attachment_without_room_for_its_crc_is_an_error_not_a_panic() {
        // Found by fuzz/fuzz_targets/recording_mcap.rs: mcap (0.26) sliced
        // `body[header_len..len - 4]` of an attachment whose data length
        // was followed by fewer than 4 bytes (a slice-index panic in every
        // build).
        let mut body = vec![0u8; 16]; // log time, create time
        body.extend_from_slice(&1u32.to_le_bytes());
        body.push(b'a'); // name
        body.extend_from_slice(&0u32.to_le_bytes()); // media type
        body.extend_from_slice(&3u64.to_le_bytes());
        body.extend_from_slice(b"xyz"); // data
        body.extend_from_slice(&0u32.to_le_bytes()); // CRC
        assert_eq!(check_record_lengths(op::ATTACHMENT, &body), Ok(()));
        for cut in 0..body.len() {
            assert!(
                check_record_lengths(op::ATTACHMENT, &body[..cut]).is_err(),
                "cut at {cut}"
            );
        }
        // A data length past the record, and the crash's shape: the length
        // and then nothing.
        let mut long = body.clone();
        long[25..33].copy_from_slice(&u64::MAX.to_le_bytes()); // the data length
        assert!(check_record_lengths(op::ATTACHMENT, &long).is_err());
        let mut bytes = b"\x89MCAP0\r\n".to_vec();
        bytes.push(op::ATTACHMENT);
        bytes.extend_from_slice(&33u64.to_le_bytes());
        bytes.extend_from_slice(&body[..33]);
        bytes.extend_from_slice(b"\x89MCAP0\r\n");
        let err = HeartTrack::from_mcap(&bytes).unwrap_err();
        assert_eq!(
            err.to_string(),
            "not a readable MCAP file: record 0x09: a field of 3 bytes overruns the record (0 bytes left)"
        );
    }

    #[test]
    fn a_record_overrunning_its_uncompressed_chunk_is_an_error_not_an_overflow() {
        // Found by fuzz/fuzz_targets/heart_mcap.rs: the mcap crate's reader
        // subtracted the record's length from the 0 bytes left of the chunk.
        let mut chunk = vec![0u8; 28]; // start, end, uncompressed size, CRC
        chunk.extend_from_slice(&0u32.to_le_bytes()); // compression: none
        chunk.extend_from_slice(&4u64.to_le_bytes()); // 4 bytes of records...
        chunk.push(op::METADATA_INDEX); // ...but a record of 9 + 16 bytes
        chunk.extend_from_slice(&16u64.to_le_bytes());
        chunk.extend_from_slice(&[0u8; 16]);
        let mut bytes = b"\x89MCAP0\r\n".to_vec();
        bytes.push(op::CHUNK);
        bytes.extend_from_slice(&(chunk.len() as u64).to_le_bytes());
        bytes.extend_from_slice(&chunk);
        bytes.extend_from_slice(b"\x89MCAP0\r\n");
        let err = HeartTrack::from_mcap(&bytes).unwrap_err();
        assert_eq!(
            err.to_string(),
            "not a readable MCAP file: record 0x06: a record of the uncompressed chunk overruns it"
        );
        // The same chunk cut short (the reader starts on a chunk before its
        // end has arrived): still an error, not an overflow.
        for cut in [bytes.len() - 9, bytes.len() - 20] {
            assert!(HeartTrack::from_mcap(&bytes[..cut]).is_err(), "{cut}");
        }
        // The product's own chunks (zstd) and an uncompressed file pass.
        let mcap = track(30).to_mcap().unwrap();
        assert_eq!(check_uncompressed_chunks(&mcap), Ok(()));
        let mut w = WriteOptions::new()
            .compression(None)
            .create(Cursor::new(Vec::new()))
            .unwrap();
        let s = w.add_schema("x", "jsonschema", b"{}").unwrap();
        let c = w.add_channel(s, TOPIC, "json", &BTreeMap::new()).unwrap();
        for i in 0..3 {
            let h = MessageHeader {
                channel_id: c,
                sequence: i,
                log_time: u64::from(i),
                publish_time: u64::from(i),
            };
            w.write_to_known_channel(&h, b"{}").unwrap();
        }
        w.finish().unwrap();
        assert_eq!(
            check_uncompressed_chunks(&w.into_inner().into_inner()),
            Ok(())
        );
    }

    #[test]
    fn corrupt_bytes_are_errors_not_results() {
        assert!(matches!(
            HeartTrack::from_mcap(b"").unwrap_err(),
            TrackError::Mcap(_)
        ));
        assert!(matches!(
            HeartTrack::from_mcap(b"t,x,y,z\n0,0,0,0\n").unwrap_err(),
            TrackError::Mcap(_)
        ));
        let mcap = track(200).to_mcap().unwrap();
        // Flip each byte of the data section in turn (stepping): the result
        // is an error or, where the byte is not checked (padding, summary
        // statistics), exactly the original track — never something else.
        let original = track(200);
        let mut changed = 0;
        for i in (8..mcap.len() - 8).step_by(3) {
            let mut bad = mcap.clone();
            bad[i] ^= 0x5a;
            match HeartTrack::from_mcap(&bad) {
                Err(_) => changed += 1,
                Ok(t) => assert_eq!(t, original, "flip at {i} changed the data silently"),
            }
        }
        assert!(changed > 0);
    }

    fn custom_mcap(topic: &str, encoding: &str, payloads: &[Vec<u8>]) -> Vec<u8> {
        let mut w = WriteOptions::new()
            .compression_threads(0)
            .create(Cursor::new(Vec::new()))
            .unwrap();
        let s = w.add_schema("x", "jsonschema", b"{}").unwrap();
        let c = w.add_channel(s, topic, encoding, &BTreeMap::new()).unwrap();
        let other = w
            .add_channel(s, "/other", "json", &BTreeMap::new())
            .unwrap();
        for (i, p) in payloads.iter().enumerate() {
            let h = |channel_id| MessageHeader {
                channel_id,
                sequence: i as u32,
                log_time: i as u64,
                publish_time: i as u64,
            };
            w.write_to_known_channel(&h(other), b"not json at all")
                .unwrap();
            w.write_to_known_channel(&h(c), p).unwrap();
        }
        w.finish().unwrap();
        w.into_inner().into_inner()
    }

    fn points(n: usize, f: impl Fn(usize) -> String) -> Vec<Vec<u8>> {
        (0..n).map(|i| f(i).into_bytes()).collect()
    }

    #[test]
    fn rejects_bad_content_with_the_message_index() {
        let good = |i: usize| {
            format!(
                r#"{{"t_s":{},"x_m":0,"y_m":0,"z_m":0,"extra":1}}"#,
                i as f64 * 0.04
            )
        };
        // Extra fields and other topics are fine.
        let ok = HeartTrack::from_mcap(&custom_mcap(TOPIC, "json", &points(25, good))).unwrap();
        assert_eq!(ok.len(), 25);

        let missing = custom_mcap("/heart/other", "json", &points(25, good));
        assert_eq!(
            HeartTrack::from_mcap(&missing).unwrap_err().to_string(),
            "MCAP file has no messages on topic `/heart/point`"
        );
        let cbor = custom_mcap(TOPIC, "cbor", &points(25, good));
        assert!(matches!(
            HeartTrack::from_mcap(&cbor).unwrap_err(),
            TrackError::Encoding { .. }
        ));
        type Payload<'a> = Box<dyn Fn(usize) -> String + 'a>;
        let cases: [(Payload, &str); 5] = [
            (
                Box::new(|i| {
                    if i == 7 {
                        "{\"t_s\":0.28,".into()
                    } else {
                        good(i)
                    }
                }),
                "MCAP message 7 on `/heart/point`: EOF while parsing",
            ),
            (
                Box::new(|i| {
                    if i == 3 {
                        r#"{"t_s":0.12,"x_m":0,"y_m":0}"#.into()
                    } else {
                        good(i)
                    }
                }),
                "MCAP message 3 on `/heart/point`: missing field `z_m`",
            ),
            (
                Box::new(|i| {
                    if i == 4 {
                        r#"{"t_s":0.16,"x_m":"a","y_m":0,"z_m":0}"#.into()
                    } else {
                        good(i)
                    }
                }),
                "MCAP message 4 on `/heart/point`: invalid type",
            ),
            (
                Box::new(|i| {
                    if i == 5 {
                        r#"{"t_s":0.2,"x_m":1e999,"y_m":0,"z_m":0}"#.into()
                    } else {
                        good(i)
                    }
                }),
                "MCAP message 5 on `/heart/point`: number out of range",
            ),
            (
                Box::new(|i| if i == 9 { good(8) } else { good(i) }),
                "sample 9: time 0.32 s is not after the previous sample's 0.32 s",
            ),
        ];
        for (f, expect) in cases {
            let err = HeartTrack::from_mcap(&custom_mcap(TOPIC, "json", &points(25, f)))
                .unwrap_err()
                .to_string();
            assert!(
                err.starts_with(expect),
                "{err:?} should start with {expect:?}"
            );
        }
        let few = custom_mcap(TOPIC, "json", &points(10, good));
        assert!(matches!(
            HeartTrack::from_mcap(&few).unwrap_err(),
            TrackError::TooFewSamples { found: 10, .. }
        ));
    }

    proptest! {
        #[test]
        fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..600)) {
            prop_assert!(HeartTrack::from_mcap(&bytes).is_err());
        }

        #[test]
        fn arbitrary_bytes_after_the_magic_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..600)) {
            let mut b = mcap::MAGIC.to_vec();
            b.extend(bytes);
            prop_assert!(HeartTrack::from_mcap(&b).is_err());
        }

        #[test]
        fn mutated_files_never_panic(
            edits in proptest::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..8),
            cut in any::<prop::sample::Index>(),
        ) {
            let mut b = track(40).to_mcap().unwrap();
            for (at, v) in edits {
                let i = at.index(b.len());
                b[i] = v;
            }
            let _ = HeartTrack::from_mcap(&b);
            let keep = cut.index(b.len());
            prop_assert!(HeartTrack::from_mcap(&b[..keep]).is_err());
        }
    }
}
