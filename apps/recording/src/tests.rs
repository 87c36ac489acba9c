use super::*;
use beatforce_ipc::{Message, ModeRequest, ProcessState, Stamp};
use mcap::WriteOptions;
use mcap::records::{MessageHeader, Metadata};
use proptest::prelude::*;
use std::collections::BTreeMap;

/// Bitwise equality of messages: `Debug` prints each `f64` in its shortest
/// round-trip form (and `-0.0` as such), so equal text ⇔ equal bits.
fn bit_eq<T: std::fmt::Debug>(a: &T, b: &T) -> bool {
    format!("{a:?}") == format!("{b:?}")
}

fn stamped<T: Message>(mut m: T, seq: u64) -> T {
    m.set_seq(seq);
    m
}

fn every_type(i: u64) -> Recording {
    let f = |k: f64| 0.001 * k + 1e-17 * i as f64 - 0.3;
    let ns = 700_000 * i;
    let seq = i + 1;
    Recording {
        meta: SessionMeta::example(),
        joint_states: vec![stamped(
            JointState::new(ns, i, [f(1.0), -0.0, 0.1, 0.2, 5e-324], [f(2.0); 5]),
            seq,
        )],
        tip_wrenches: vec![stamped(
            TipWrench::new(ns, i, [1.0 / 3.0, f(3.0), 0.0]),
            seq,
        )],
        torque_commands: vec![stamped(
            JointTorqueCommand::new(ns, i, [f(4.0); 5]).with_inputs(seq, seq + 7),
            seq,
        )],
        tracking_samples: vec![stamped(
            TrackingSample::new(ns.saturating_sub(50), [f(5.0); 3], i.is_multiple_of(2)),
            seq,
        )],
        tracker_status: vec![stamped(TrackerStatus::new(ns, i, i, i + 1, 1), seq)],
        heart_estimates: vec![stamped(
            HeartEstimate::new(ns, [f(6.0); 3], [0.01; 3], [0.1; 3], 0.001, 42, true, false),
            seq,
        )],
        heart_truth: vec![stamped(
            HeartTruth::new(ns, [f(7.0); 3], [0.02; 3], [-0.5; 3]),
            seq,
        )],
        console_commands: vec![stamped(
            ConsoleCommand::new(
                ns,
                [0.0, 0.0, 0.1],
                [f(8.0), 0.0, 1.5],
                ModeRequest::Force,
                true,
                false,
            ),
            seq,
        )],
        controller_states: vec![stamped(
            ControllerState::new(
                ns,
                beatforce_ipc::ControllerMode::Force,
                [1.0; 3],
                [f(9.0); 3],
                beatforce_ipc::fault::DEADMAN,
            ),
            seq,
        )],
        heartbeats: ProcessKind::ALL
            .iter()
            .map(|k| {
                (
                    *k,
                    vec![stamped(
                        Heartbeat::new(ns, *k, 1000 + i as u32, ProcessState::Running),
                        seq,
                    )],
                )
            })
            .collect(),
    }
}

/// Writes `recs` (their messages appended channel by channel) to `path`.
fn write_all(path: &Path, recs: &[Recording]) -> RecordingSummary {
    let mut w = RecordingWriter::create(path, &recs[0].meta).unwrap();
    for r in recs {
        for m in &r.joint_states {
            w.write(Channel::D2m2MeasuredJs, m).unwrap();
        }
        for m in &r.tip_wrenches {
            w.write(Channel::D2m2MeasuredCf, m).unwrap();
        }
        for m in &r.torque_commands {
            w.write(Channel::D2m2ServoJf, m).unwrap();
        }
        for m in &r.tracking_samples {
            w.write(Channel::DavinciMeasuredCp, m).unwrap();
        }
        for m in &r.tracker_status {
            w.write(Channel::DavinciOperatingState, m).unwrap();
        }
        for m in &r.heart_estimates {
            w.write(Channel::HeartEstimate, m).unwrap();
        }
        for m in &r.heart_truth {
            w.write(Channel::HeartMeasuredCp, m).unwrap();
        }
        for m in &r.console_commands {
            w.write(Channel::ConsoleSetpointCp, m).unwrap();
        }
        for m in &r.controller_states {
            w.write(Channel::ControllerOperatingState, m).unwrap();
        }
        for (k, v) in &r.heartbeats {
            for m in v {
                w.write(Channel::Heartbeat(*k), m).unwrap();
            }
        }
    }
    w.finish().unwrap()
}

fn merged(recs: &[Recording]) -> Recording {
    let mut out = Recording {
        meta: recs[0].meta.clone(),
        heartbeats: ProcessKind::ALL.iter().map(|k| (*k, Vec::new())).collect(),
        ..Recording::default()
    };
    for r in recs {
        out.joint_states.extend(&r.joint_states);
        out.tip_wrenches.extend(&r.tip_wrenches);
        out.torque_commands.extend(&r.torque_commands);
        out.tracking_samples.extend(&r.tracking_samples);
        out.tracker_status.extend(&r.tracker_status);
        out.heart_estimates.extend(&r.heart_estimates);
        out.heart_truth.extend(&r.heart_truth);
        out.console_commands.extend(&r.console_commands);
        out.controller_states.extend(&r.controller_states);
        for (i, (_, v)) in r.heartbeats.iter().enumerate() {
            out.heartbeats[i].1.extend(v);
        }
    }
    out
}

#[test]
fn every_channel_round_trips_bit_exactly_through_a_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("s.mcap");
    let recs: Vec<Recording> = (0..50).map(every_type).collect();
    let summary = write_all(&path, &recs);
    assert_eq!(summary.recorded.len(), Channel::ALL.len());
    assert!(summary.recorded.values().all(|n| *n == 50));
    assert!(!partial_path(&path).exists());
    assert_eq!(summary.bytes, std::fs::metadata(&path).unwrap().len());
    let back = Recording::read(&path).unwrap();
    let want = merged(&recs);
    assert!(bit_eq(&back, &want));
    for c in Channel::ALL {
        assert_eq!(back.count(c), 50, "{c}");
    }
}

#[test]
fn layout_is_what_foxglove_reads() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("s.mcap");
    write_all(&path, &[every_type(3)]);
    let bytes = std::fs::read(&path).unwrap();
    let msgs: Vec<_> = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(Result::unwrap)
        .collect();
    assert_eq!(msgs.len(), Channel::ALL.len());
    let js = msgs
        .iter()
        .find(|m| m.channel.topic == "/d2m2/measured_js")
        .unwrap();
    assert_eq!(js.channel.message_encoding, "json");
    let schema = js.channel.schema.as_ref().unwrap();
    assert_eq!(schema.name, "beatforce.JointState");
    assert_eq!(schema.encoding, "jsonschema");
    let s: serde_json::Value = serde_json::from_slice(&schema.data).unwrap();
    assert_eq!(s["properties"]["q_rad"]["type"], "array");
    assert_eq!(s["properties"]["q_rad"]["items"]["type"], "number");
    assert_eq!(s["properties"]["capture_ns"]["type"], "integer");
    assert_eq!(js.log_time, 2_100_000);
    assert_eq!(js.publish_time, js.log_time);
    let v: serde_json::Value = serde_json::from_slice(&js.data).unwrap();
    assert_eq!(v["step"], 3);
    assert_eq!(v["seq"], 4);
    assert_eq!(v["q_rad"].as_array().unwrap().len(), 5);
    // Every schema's properties are exactly the JSON's keys.
    for m in &msgs {
        let s: serde_json::Value =
            serde_json::from_slice(&m.channel.schema.as_ref().unwrap().data).unwrap();
        let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
        let mut a: Vec<_> = s["properties"].as_object().unwrap().keys().collect();
        let mut b: Vec<_> = v.as_object().unwrap().keys().collect();
        a.sort();
        b.sort();
        assert_eq!(a, b, "{}", m.channel.topic);
    }
    // The metadata.
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    assert_eq!(summary.metadata_indexes.len(), 1);
    let meta = mcap::read::metadata(&bytes, &summary.metadata_indexes[0]).unwrap();
    assert_eq!(meta.name, "beatforce.session");
    assert_eq!(meta.metadata["scenario"], "\"paper-fig6\"");
    assert_eq!(meta.metadata["heart_input"], "\"estimate\"");
    assert_eq!(meta.metadata["noise_mm"], "null");
}

#[test]
fn the_writer_refuses_wrong_types_and_bad_content() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("s.mcap");
    let mut w = RecordingWriter::create(&path, &SessionMeta::example()).unwrap();
    let js = stamped(JointState::new(1, 0, [0.0; 5], [0.0; 5]), 1);
    let e = w
        .write(Channel::D2m2MeasuredCf, &js)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("/d2m2/measured_cf") && e.contains("JointState"),
        "{e}"
    );
    let bad = stamped(JointState::new(1, 0, [9.0; 5], [0.0; 5]), 1);
    let e = w
        .write(Channel::D2m2MeasuredJs, &bad)
        .unwrap_err()
        .to_string();
    assert!(e.contains("content check failed"), "{e}");
    assert_eq!(w.count(Channel::D2m2MeasuredJs), 0);
    // Not complete until finished.
    assert!(!path.exists() && partial_path(&path).exists());
    w.finish().unwrap();
    assert!(path.exists() && !partial_path(&path).exists());
    let r = Recording::read(&path).unwrap();
    assert!(r.joint_states.is_empty());
}

#[test]
fn an_invalid_tracking_sample_is_recorded_with_a_zero_position() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("s.mcap");
    let mut w = RecordingWriter::create(&path, &SessionMeta::example()).unwrap();
    let s = TrackingSample {
        position_m: [f64::NAN; 3],
        ..stamped(TrackingSample::new(5, [0.0; 3], false), 1)
    };
    w.write(Channel::DavinciMeasuredCp, &s).unwrap();
    w.finish().unwrap();
    let r = Recording::read(&path).unwrap();
    assert_eq!(r.tracking_samples[0].position_m, [0.0; 3]);
    assert_eq!(r.tracking_samples[0].valid(), Some(false));
}

#[test]
fn every_truncation_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("s.mcap");
    let recs: Vec<Recording> = (0..20).map(every_type).collect();
    write_all(&path, &recs);
    let bytes = std::fs::read(&path).unwrap();
    let n = bytes.len();
    let mut cuts: Vec<usize> = (0..n).step_by(13).collect();
    cuts.extend([1, 8, 9, n / 2, n - 9, n - 8, n - 1]);
    for cut in cuts {
        let err = Recording::from_bytes(&bytes[..cut], "cut.mcap").unwrap_err();
        let s = err.to_string();
        assert!(s.starts_with("cut.mcap: "), "{s}");
        assert!(!s.contains('\n'), "{s}");
    }
    // And a file on disk.
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..n / 2]).unwrap();
    let e = Recording::read(&cut).unwrap_err().to_string();
    assert!(e.contains("cut.mcap") && e.contains("MCAP"), "{e}");
    let e = Recording::read(&dir.path().join("none.mcap"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("none.mcap: cannot open"), "{e}");
}

/// Found by `fuzz/fuzz_targets/recording_mcap.rs` (its seed
/// `regression-record-overruns-uncompressed-chunk.mcap`): a record longer
/// than what is left of its uncompressed chunk made the `mcap` crate's
/// reader subtract past zero (a panic with overflow checks on, a wrapped
/// count and a later, unrelated error without). Both readers now refuse
/// the chunk by name before reading it.
#[test]
fn a_record_overrunning_its_uncompressed_chunk_is_an_error_not_an_overflow() {
    let bytes = include_bytes!(
        "../../../fuzz/corpus/recording_mcap/regression-record-overruns-uncompressed-chunk.mcap"
    );
    // The seed's chunk is cut short: the chunk is now read only once it is
    // whole, so the file is a torn one.
    let e = Recording::from_bytes(bytes, "f.mcap")
        .unwrap_err()
        .to_string();
    assert_eq!(e, "f.mcap: MCAP: MCAP file ended in the middle of a record");
    assert!(Recording::recover_from_bytes(bytes, "f.mcap").is_err());
    // The same damage in a whole chunk: 4 bytes of records declared, a
    // record of 9 + 16 bytes inside.
    let mut chunk = vec![0u8; 28]; // start, end, uncompressed size, CRC
    chunk.extend_from_slice(&0u32.to_le_bytes()); // compression: none
    chunk.extend_from_slice(&4u64.to_le_bytes());
    chunk.push(0x0d); // a metadata index record
    chunk.extend_from_slice(&16u64.to_le_bytes());
    chunk.extend_from_slice(&[0u8; 16]);
    let mut whole = b"\x89MCAP0\r\n".to_vec();
    whole.push(0x06);
    whole.extend_from_slice(&(chunk.len() as u64).to_le_bytes());
    whole.extend_from_slice(&chunk);
    whole.extend_from_slice(b"\x89MCAP0\r\n");
    let want = "f.mcap: MCAP: record 0x06: a record of the uncompressed chunk overruns it";
    let e = Recording::from_bytes(&whole, "f.mcap")
        .unwrap_err()
        .to_string();
    assert_eq!(e, want);
    match Recording::recover_from_bytes(&whole, "f.mcap") {
        Err(e) => assert!(e.to_string().contains("overruns it"), "{e}"),
        Ok((_, report)) => panic!("recovered from a damaged first chunk: {report:?}"),
    }
    // The product's own files (zstd chunks) still read, strictly and
    // recovered, with every chunk.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("s.mcap");
    let recs: Vec<Recording> = (0..20).map(every_type).collect();
    write_all(&path, &recs);
    let strict = Recording::read(&path).unwrap();
    let (recovered, report) = Recording::read_recovered(&path).unwrap();
    assert!(report.complete, "{report:?}");
    assert_eq!(strict.total_messages(), recovered.total_messages());
    assert_eq!(strict.total_messages(), merged(&recs).total_messages());
}

/// Found by `fuzz/fuzz_targets/recording_mcap.rs` (seed
/// `regression-attachment-without-room-for-its-crc.mcap`): an attachment
/// record whose data length is followed by fewer than 4 bytes made
/// `mcap::parse_record` slice out of bounds (a panic in every build).
#[test]
fn an_attachment_without_room_for_its_crc_is_an_error_not_a_panic() {
    let bytes = include_bytes!(
        "../../../fuzz/corpus/recording_mcap/regression-attachment-without-room-for-its-crc.mcap"
    );
    let e = Recording::from_bytes(bytes, "f.mcap")
        .unwrap_err()
        .to_string();
    assert!(e.starts_with("f.mcap: MCAP: record 0x09: "), "{e}");
    assert!(!e.contains('\n'), "{e}");
    match Recording::recover_from_bytes(bytes, "f.mcap") {
        Err(e) => assert!(!e.to_string().contains('\n'), "{e}"),
        Ok((_, report)) => assert!(!report.complete, "{report:?}"),
    }
}

/// An MCAP file with our channel for `channel` and raw JSON payloads.
fn custom(channel: Channel, payloads: &[&str], with_meta: bool) -> Vec<u8> {
    let mut w = WriteOptions::new()
        .compression_threads(0)
        .create(std::io::Cursor::new(Vec::new()))
        .unwrap();
    let (name, schema) = schema_of(channel);
    let s = w.add_schema(name, "jsonschema", schema.as_bytes()).unwrap();
    let c = w
        .add_channel(s, &topic(channel), "json", &BTreeMap::new())
        .unwrap();
    if with_meta {
        w.write_metadata(&Metadata {
            name: META_NAME.into(),
            metadata: SessionMeta::example().to_map().unwrap(),
        })
        .unwrap();
    }
    for (i, p) in payloads.iter().enumerate() {
        w.write_to_known_channel(
            &MessageHeader {
                channel_id: c,
                sequence: i as u32,
                log_time: i as u64,
                publish_time: i as u64,
            },
            p.as_bytes(),
        )
        .unwrap();
    }
    w.finish().unwrap();
    w.into_inner().into_inner()
}

#[test]
fn bad_messages_name_the_topic_and_index() {
    let good = r#"{"capture_ns":1,"seq":1,"step":0,"force_n":[0,0,1]}"#;
    let ok = Recording::from_bytes(&custom(Channel::D2m2MeasuredCf, &[good], true), "f").unwrap();
    assert_eq!(ok.tip_wrenches.len(), 1);
    for (bad, needle) in [
        (
            r#"{"capture_ns":1,"seq":2,"step":0,"force_n":[0,0,1000]}"#,
            "content check failed",
        ),
        (
            r#"{"capture_ns":1,"seq":2,"step":0,"force_n":[0,0]}"#,
            "invalid length",
        ),
        (
            r#"{"capture_ns":1,"seq":2,"step":0,"force_n":[0,0,1],"x":1}"#,
            "unknown field",
        ),
        (r#"{"capture_ns":1,"seq":2,"step":0}"#, "missing field"),
        ("{", "EOF"),
    ] {
        let e = Recording::from_bytes(&custom(Channel::D2m2MeasuredCf, &[good, bad], true), "f")
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("f: message 1 on /d2m2/measured_cf: ") && e.contains(needle),
            "{e}"
        );
    }
    let e = Recording::from_bytes(&custom(Channel::D2m2MeasuredCf, &[good], false), "f")
        .unwrap_err()
        .to_string();
    assert_eq!(e, "f: metadata `beatforce.session`: missing");
    // A heartbeat on another process's channel.
    let hb = r#"{"capture_ns":1,"seq":1,"pid":7,"kind":1,"state":2}"#;
    let e = Recording::from_bytes(
        &custom(Channel::Heartbeat(ProcessKind::Console), &[hb], true),
        "f",
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("another process kind"), "{e}");
}

fn finite() -> impl Strategy<Value = f64> {
    any::<f64>().prop_filter("finite", |x| x.is_finite())
}

fn arr<const N: usize>() -> impl Strategy<Value = [f64; N]> {
    proptest::array::uniform(finite())
}

fn round_trip<T: Recorded>(m: T) -> Result<(), TestCaseError> {
    let mut buf = Vec::new();
    m.encode(&mut buf).unwrap();
    let back = T::decode(&buf).unwrap();
    prop_assert!(
        bit_eq(&back, &m),
        "{m:?} → {}",
        String::from_utf8_lossy(&buf)
    );
    Ok(())
}

fn stamp() -> impl Strategy<Value = Stamp> {
    (any::<u64>(), any::<u64>()).prop_map(|(capture_ns, seq)| Stamp { capture_ns, seq })
}

proptest! {
    #[test]
    fn encode_decode_is_bit_identical_for_every_type(
        st in stamp(), n in any::<u64>(), k in any::<u64>(), u in any::<u32>(), b in any::<u8>(),
        a5 in arr::<5>(), b5 in arr::<5>(), a3 in arr::<3>(), b3 in arr::<3>(), c3 in arr::<3>(),
        x in finite(),
    ) {
        round_trip(JointState { stamp: st, step: n, q_rad: a5, qd_rad_s: b5 })?;
        round_trip(TipWrench { stamp: st, step: n, force_n: a3 })?;
        round_trip(JointTorqueCommand { stamp: st, answers_step: n, tau_nm: a5, heart_seq: k, console_seq: n ^ k })?;
        round_trip(TrackingSample { stamp: st, ..TrackingSample::new(0, a3, b % 2 == 0) })?;
        round_trip(TrackerStatus { stamp: st, step: n, samples_sent: k, captured: n, dropped: u as u64 })?;
        round_trip(HeartEstimate {
            stamp: st, x_m: a3, xd_m_s: b3, xdd_m_s2: c3, position_std_m: x,
            newest_measurement_age_ns: k, heart_rate_hz: x, converged: b, tracking_stale: b ^ 1,
            _pad: [0; 6],
        })?;
        round_trip(HeartTruth { stamp: st, x_m: a3, xd_m_s: b3, xdd_m_s2: c3 })?;
        round_trip(ConsoleCommand {
            stamp: st, tip_setpoint_m: a3, desired_force_n: b3, mode_request: b,
            deadman: b ^ 3, clutch: b ^ 5, _pad: [0; 5],
        })?;
        round_trip(ControllerState {
            stamp: st, answers_step: n, desired_force_n: a3, requested_force_n: c3,
            measured_force_n: b3, setpoint_m: a3, fault_bits: u, mode: b, _pad: [0; 3],
        })?;
        round_trip(Heartbeat { stamp: st, pid: u, kind: b, state: b ^ 9, _pad: [0; 2] })?;
    }

    #[test]
    fn mutated_files_never_panic(
        edits in proptest::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..6),
        cut in any::<prop::sample::Index>(),
    ) {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("s.mcap");
        write_all(&path, &[every_type(1), every_type(2)]);
        let mut b = std::fs::read(&path).unwrap();
        let keep = cut.index(b.len());
        prop_assert!(Recording::from_bytes(&b[..keep], "f").is_err());
        for (at, v) in edits {
            let i = at.index(b.len());
            b[i] = v;
        }
        let _ = Recording::from_bytes(&b, "f");
    }

    #[test]
    fn arbitrary_bytes_are_errors(bytes in proptest::collection::vec(any::<u8>(), 0..400)) {
        prop_assert!(Recording::from_bytes(&bytes, "f").is_err());
    }
}

// ------------------------------------------------------------ crash safety

/// Writes the messages of `r` (one per channel) without finishing.
fn write_one(w: &mut RecordingWriter, r: &Recording) {
    w.write(Channel::D2m2MeasuredJs, &r.joint_states[0])
        .unwrap();
    w.write(Channel::D2m2MeasuredCf, &r.tip_wrenches[0])
        .unwrap();
    w.write(Channel::D2m2ServoJf, &r.torque_commands[0])
        .unwrap();
    w.write(Channel::DavinciMeasuredCp, &r.tracking_samples[0])
        .unwrap();
    w.write(Channel::DavinciOperatingState, &r.tracker_status[0])
        .unwrap();
    w.write(Channel::HeartEstimate, &r.heart_estimates[0])
        .unwrap();
    w.write(Channel::HeartMeasuredCp, &r.heart_truth[0])
        .unwrap();
    w.write(Channel::ConsoleSetpointCp, &r.console_commands[0])
        .unwrap();
    w.write(Channel::ControllerOperatingState, &r.controller_states[0])
        .unwrap();
    for (k, v) in &r.heartbeats {
        w.write(Channel::Heartbeat(*k), &v[0]).unwrap();
    }
}

fn no_auto_chunks() -> WriterOptions {
    WriterOptions {
        chunk_max_messages: u64::MAX,
        chunk_max_bytes: MAX_CHUNK_BYTES,
        sync_chunks: false,
    }
}

/// A writer "killed" after `flushed` batches of one message per channel,
/// each flushed as its own chunk, and one more batch left unflushed: the
/// `.partial` file's bytes and its size after creation and after each flush.
fn killed_writer(dir: &Path, flushed: u64) -> (Vec<u8>, Vec<u64>, Vec<Recording>) {
    let path = dir.join("k.mcap");
    let partial = partial_path(&path);
    let mut w =
        RecordingWriter::create_with(&path, &SessionMeta::example(), no_auto_chunks()).unwrap();
    let size = || std::fs::metadata(&partial).unwrap().len();
    let mut sizes = vec![size()];
    let recs: Vec<Recording> = (0..flushed).map(every_type).collect();
    for r in &recs {
        write_one(&mut w, r);
        assert_eq!(w.unflushed(), Channel::ALL.len() as u64);
        assert_eq!(
            size(),
            *sizes.last().unwrap(),
            "nothing written before the flush"
        );
        w.flush().unwrap();
        assert_eq!(w.unflushed(), 0);
        sizes.push(size());
    }
    assert_eq!(w.chunks(), flushed);
    write_one(&mut w, &every_type(999));
    // A kill: no destructor runs, what the process holds is lost.
    std::mem::forget(w);
    (std::fs::read(&partial).unwrap(), sizes, recs)
}

#[test]
fn a_killed_writer_leaves_every_flushed_chunk_readable_and_only_those() {
    let dir = tempfile::tempdir().unwrap();
    let (bytes, sizes, recs) = killed_writer(dir.path(), 4);
    assert_eq!(bytes.len() as u64, *sizes.last().unwrap());
    assert!(
        Recording::from_bytes(&bytes, "k").is_err(),
        "not a finished file"
    );
    let (rec, rep) = Recording::recover_from_bytes(&bytes, "k").unwrap();
    assert!(bit_eq(&rec, &merged(&recs)));
    assert!(!rep.complete);
    assert_eq!(rep.messages_read, 4 * Channel::ALL.len() as u64);
    // The schema/channel chunk and the four message chunks.
    assert_eq!(rep.chunks_read, 5);
    assert_eq!(
        (rep.bytes_read, rep.bytes_discarded),
        (bytes.len() as u64, 0)
    );
    assert!(
        rep.reason.as_deref().unwrap().contains("unfinished"),
        "{rep:?}"
    );

    // Cut at every byte from the third chunk's start on: exactly the
    // chunks that are whole. A chunk is whole once its record is, before
    // the message indexes that follow it (which `sizes` include).
    let mut last = 0;
    for cut in sizes[2] as usize..=bytes.len() {
        let flushed = sizes.iter().rposition(|s| *s as usize <= cut).unwrap();
        let (rec, rep) = Recording::recover_from_bytes(&bytes[..cut], "k")
            .unwrap_or_else(|e| panic!("cut {cut}: {e}"));
        let whole = batches_in(&rec, &recs).unwrap_or_else(|| panic!("cut {cut}: not a prefix"));
        assert!(
            whole == flushed || whole == flushed + 1,
            "cut {cut}: {whole}"
        );
        assert!(whole >= last, "cut {cut}: fewer chunks than a shorter cut");
        last = whole;
        assert_eq!(rep.messages_read, (whole * Channel::ALL.len()) as u64);
        assert!(!rep.complete);
        assert!(rep.bytes_read >= sizes[flushed] && rep.bytes_read <= cut as u64);
        assert_eq!(rep.bytes_read + rep.bytes_discarded, cut as u64);
        assert!(rep.reason.is_some());
    }
    assert_eq!(last, 4);
    // Before the metadata is whole there is nothing to recover; after it,
    // an empty recording.
    for cut in 0..sizes[0] as usize {
        if let Ok((rec, rep)) = Recording::recover_from_bytes(&bytes[..cut], "k") {
            assert_eq!(rep.messages_read, 0, "cut {cut}");
            assert_eq!(rec.meta, SessionMeta::example());
        }
    }
    let e = Recording::recover_from_bytes(&bytes[..20], "k")
        .unwrap_err()
        .to_string();
    assert!(e.starts_with("k: MCAP: nothing to recover: at byte"), "{e}");
    let (rec, _) = Recording::recover_from_bytes(&bytes[..sizes[0] as usize], "k").unwrap();
    assert_eq!(rec.total_messages(), 0);
}

#[test]
fn a_finished_file_recovers_whole_and_any_cut_of_its_tail_keeps_the_chunks() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("f.mcap");
    let mut w =
        RecordingWriter::create_with(&path, &SessionMeta::example(), no_auto_chunks()).unwrap();
    let recs: Vec<Recording> = (0..3).map(every_type).collect();
    let mut last_chunk_start = 0;
    for r in &recs {
        last_chunk_start = std::fs::metadata(w.partial_path()).unwrap().len();
        write_one(&mut w, r);
        w.flush().unwrap();
    }
    let data_end = std::fs::metadata(w.partial_path()).unwrap().len();
    let summary = w.finish().unwrap();
    assert_eq!(summary.chunks, 3);
    let bytes = std::fs::read(&path).unwrap();
    let (rec, rep) = Recording::read_recovered(&path).unwrap();
    assert!(rep.complete, "{rep:?}");
    assert_eq!(rep.reason, None);
    assert_eq!(
        (rep.bytes_read, rep.bytes_discarded),
        (bytes.len() as u64, 0)
    );
    assert!(bit_eq(&rec, &Recording::read(&path).unwrap()));
    let mut last = 2;
    // Every byte of the last chunk and its indexes, then through the
    // summary in steps.
    let tail = data_end as usize + 64;
    let cuts = (last_chunk_start as usize..tail).chain((tail..bytes.len()).step_by(7));
    for cut in cuts {
        let (rec, rep) = Recording::recover_from_bytes(&bytes[..cut], "f").unwrap();
        let whole = batches_in(&rec, &recs).unwrap_or_else(|| panic!("cut {cut}: not a prefix"));
        assert!(whole >= last && whole <= 3, "cut {cut}: {whole}");
        if cut as u64 >= data_end {
            assert_eq!(whole, 3, "cut {cut}");
        }
        last = whole;
        assert!(!rep.complete, "cut {cut}");
        assert!(Recording::from_bytes(&bytes[..cut], "f").is_err());
    }
}

/// How many of `recs` (whole, in order) `rec` holds, if it is such a prefix.
fn batches_in(rec: &Recording, recs: &[Recording]) -> Option<usize> {
    (0..=recs.len()).find(|n| bit_eq(rec, &merged_or_empty(&recs[..*n])))
}

fn merged_or_empty(recs: &[Recording]) -> Recording {
    if recs.is_empty() {
        Recording {
            meta: SessionMeta::example(),
            heartbeats: ProcessKind::ALL.iter().map(|k| (*k, Vec::new())).collect(),
            ..Recording::default()
        }
    } else {
        merged(recs)
    }
}

#[test]
fn chunks_close_at_the_message_limit() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("c.mcap");
    let opts = WriterOptions {
        chunk_max_messages: 7,
        ..no_auto_chunks()
    };
    let mut w = RecordingWriter::create_with(&path, &SessionMeta::example(), opts).unwrap();
    let mut sent = Vec::new();
    for i in 0..20u64 {
        let m = stamped(TipWrench::new(i, i, [0.0, 0.0, 1.0]), i + 1);
        w.write(Channel::D2m2MeasuredCf, &m).unwrap();
        sent.push(m);
    }
    assert_eq!((w.chunks(), w.unflushed()), (2, 6));
    let partial = w.partial_path().to_owned();
    let (rec, rep) = Recording::read_recovered(&partial).unwrap();
    assert_eq!(rec.tip_wrenches, sent[..14]);
    assert_eq!(rep.messages_read, 14);
    std::mem::forget(w);
    for bad in [
        WriterOptions {
            chunk_max_messages: 0,
            ..no_auto_chunks()
        },
        WriterOptions {
            chunk_max_bytes: MAX_CHUNK_BYTES + 1,
            ..no_auto_chunks()
        },
    ] {
        let e =
            RecordingWriter::create_with(&dir.path().join("b.mcap"), &SessionMeta::example(), bad)
                .err()
                .unwrap()
                .to_string();
        assert!(e.contains("bad writer options"), "{e}");
    }
}

#[test]
fn a_leftover_partial_file_is_moved_aside_never_replaced() {
    let dir = tempfile::tempdir().unwrap();
    let (_, _, first) = killed_writer(dir.path(), 2);
    let path = dir.path().join("k.mcap");
    let w = RecordingWriter::create(&path, &SessionMeta::example()).unwrap();
    let aside = aside_path(&path, 1);
    assert_eq!(w.moved_aside(), Some(aside.as_path()));
    assert!(aside.ends_with("k.mcap.1.partial"));
    let (rec, _) = Recording::read_recovered(&aside).unwrap();
    assert!(bit_eq(&rec, &merged(&first)));
    std::mem::forget(w);
    // The next one goes to .2, and a finished writer leaves no .partial.
    let mut w = RecordingWriter::create(&path, &SessionMeta::example()).unwrap();
    assert_eq!(w.moved_aside(), Some(aside_path(&path, 2).as_path()));
    assert!(aside.exists());
    write_one(&mut w, &every_type(5));
    w.finish().unwrap();
    assert!(!partial_path(&path).exists());
    assert_eq!(
        Recording::read(&path).unwrap().total_messages(),
        Channel::ALL.len()
    );
    assert_eq!(
        Recording::read_recovered(&aside_path(&path, 2))
            .unwrap()
            .0
            .total_messages(),
        0
    );
}

#[test]
fn a_heartbeat_on_another_process_channel_is_refused_and_the_writer_goes_on() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("h.mcap");
    let mut w = RecordingWriter::create(&path, &SessionMeta::example()).unwrap();
    let hb = stamped(
        Heartbeat::new(1, ProcessKind::D2m2Driver, 7, ProcessState::Running),
        1,
    );
    let e = w
        .write(Channel::Heartbeat(ProcessKind::Console), &hb)
        .unwrap_err();
    assert!(matches!(e, RecordingError::Refused { .. }), "{e}");
    assert!(e.to_string().contains("another process kind"), "{e}");
    w.write(Channel::Heartbeat(ProcessKind::D2m2Driver), &hb)
        .unwrap();
    w.finish().unwrap();
    let r = Recording::read(&path).unwrap();
    assert_eq!(r.heartbeats_of(ProcessKind::D2m2Driver), [hb]);
    assert!(r.heartbeats_of(ProcessKind::Console).is_empty());
}

/// Per channel, `part`'s messages are the first ones of `full`'s.
fn is_prefix(part: &Recording, full: &Recording) -> bool {
    fn pre<T: std::fmt::Debug>(a: &[T], b: &[T]) -> bool {
        a.len() <= b.len() && bit_eq(&a, &&b[..a.len()])
    }
    pre(&part.joint_states, &full.joint_states)
        && pre(&part.tip_wrenches, &full.tip_wrenches)
        && pre(&part.torque_commands, &full.torque_commands)
        && pre(&part.tracking_samples, &full.tracking_samples)
        && pre(&part.tracker_status, &full.tracker_status)
        && pre(&part.heart_estimates, &full.heart_estimates)
        && pre(&part.heart_truth, &full.heart_truth)
        && pre(&part.console_commands, &full.console_commands)
        && pre(&part.controller_states, &full.controller_states)
        && part
            .heartbeats
            .iter()
            .zip(&full.heartbeats)
            .all(|((_, a), (_, b))| pre(a, b))
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn recovery_of_cut_or_mutated_files_never_panics_and_cuts_keep_a_prefix(
        edits in proptest::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 0..8),
        cut in any::<prop::sample::Index>(),
        finished in any::<bool>(),
    ) {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.mcap");
        let opts = WriterOptions { chunk_max_messages: 20, ..no_auto_chunks() };
        let mut w = RecordingWriter::create_with(&path, &SessionMeta::example(), opts).unwrap();
        for i in 0..6 {
            write_one(&mut w, &every_type(i));
        }
        let bytes = if finished {
            w.finish().unwrap();
            std::fs::read(&path).unwrap()
        } else {
            w.flush().unwrap();
            let b = std::fs::read(partial_path(&path)).unwrap();
            std::mem::forget(w);
            b
        };
        let full = Recording::recover_from_bytes(&bytes, "p").unwrap().0;
        prop_assert_eq!(full.total_messages(), 6 * Channel::ALL.len());
        let keep = cut.index(bytes.len() + 1);
        if let Ok((part, rep)) = Recording::recover_from_bytes(&bytes[..keep], "p") {
            prop_assert!(is_prefix(&part, &full));
            prop_assert_eq!(rep.bytes_read + rep.bytes_discarded, keep as u64);
            prop_assert_eq!(rep.messages_read as usize, part.total_messages());
        }
        let mut b = bytes.clone();
        for (at, v) in edits {
            let i = at.index(b.len());
            b[i] = v;
        }
        let _ = Recording::recover_from_bytes(&b, "p");
        let _ = Recording::recover_from_bytes(&b[..keep], "p");
    }
}

#[test]
fn a_string_longer_than_its_record_is_an_error_not_a_4_gib_allocation() {
    // Found by fuzz/fuzz_targets/recording_mcap.rs: a schema record declaring
    // a 4 GiB name made the mcap crate reserve 4 GiB before failing.
    let mut bytes = b"\x89MCAP0\r\n".to_vec();
    bytes.push(mcap::records::op::SCHEMA);
    bytes.extend_from_slice(&6u64.to_le_bytes());
    bytes.extend_from_slice(&1u16.to_le_bytes());
    bytes.extend_from_slice(&u32::MAX.to_le_bytes());
    bytes.extend_from_slice(b"\x89MCAP0\r\n");
    let e = Recording::from_bytes(&bytes, "p.mcap")
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with("p.mcap: ") && e.contains("overruns the record"),
        "{e}"
    );
    assert!(Recording::recover_from_bytes(&bytes, "p.mcap").is_err());
}

#[test]
fn a_chunk_with_one_bad_message_is_dropped_whole_and_ends_the_recovery() {
    let good = r#"{"capture_ns":1,"seq":1,"step":0,"force_n":[0,0,1]}"#;
    let bad = r#"{"capture_ns":2,"seq":2,"step":1,"force_n":[0,0,1000]}"#;
    let bytes = custom(Channel::D2m2MeasuredCf, &[good, good, bad, good], true);
    let (rec, rep) = Recording::recover_from_bytes(&bytes, "b").unwrap();
    assert!(rec.tip_wrenches.is_empty(), "{:?}", rec.tip_wrenches);
    assert_eq!(rep.messages_read, 0);
    assert!(!rep.complete);
    let why = rep.reason.unwrap();
    assert!(
        why.contains("message 2 on /d2m2/measured_cf") && why.contains("content check failed"),
        "{why}"
    );
    assert!(!why.contains("b: "), "the path is not repeated: {why}");
    // The same file without the bad message recovers whole.
    let bytes = custom(Channel::D2m2MeasuredCf, &[good], true);
    let (rec, rep) = Recording::recover_from_bytes(&bytes, "b").unwrap();
    assert!(rep.complete && rep.reason.is_none(), "{rep:?}");
    assert_eq!(rec.tip_wrenches.len(), 1);
}
