//! Receivers reject NaN, out-of-range values, repeated and reversed
//! sequence numbers and stale samples that really crossed iceoryx2, count
//! them per reason, and never return them; senders refuse bad content;
//! a recorder-sized buffer keeps every sample, a control buffer the newest.

mod common;

use std::time::Duration;

use beatforce_ipc::*;
use common::Instance;

const T0: u64 = 7_000_000_000;

fn wrench(capture_ns: u64, seq: u64, force_n: [f64; 3]) -> TipWrench {
    let mut m = TipWrench::new(capture_ns, seq, force_n);
    m.set_seq(seq);
    m
}

#[test]
fn receivers_reject_and_count_bad_samples() {
    let inst = Instance::new("val");
    let s = inst.session("v");
    let ch = Channel::D2m2MeasuredCf;
    let mut sub = s
        .subscriber::<TipWrench>(ch, SubscriberOptions::new().buffer_size(64))
        .expect("sub");
    let mut publ = s.publisher::<TipWrench>(ch).expect("pub");
    let max_age = ch.bounds().max_age_ns;

    let sent = [
        wrench(T0, 1, [1.0, 0.0, 0.0]),           // ok
        wrench(T0, 2, [f64::NAN, 0.0, 0.0]),      // non-finite
        wrench(T0, 3, [0.0, f64::INFINITY, 0.0]), // non-finite
        wrench(T0, 4, [0.0, 0.0, 150.0]),         // out of range (> 100 N)
        wrench(T0, 4, [0.0, 0.0, 1.0]),           // repeated sequence
        wrench(T0, 3, [0.0, 0.0, 1.0]),           // reversed sequence
        wrench(T0 - max_age - 1, 5, [0.0; 3]),    // stale
        wrench(T0, 0, [0.0; 3]),                  // sequence 0 is never valid
        wrench(T0, 6, [0.0, 2.0, 0.0]),           // ok
    ];
    for m in &sent {
        publ.send_raw(m).expect("send_raw");
    }
    assert_eq!(
        sub.wait_for(Duration::from_secs(5)).expect("wait"),
        WaitOutcome::Ready
    );
    let mut got = Vec::new();
    while let Some(m) = sub.try_receive(T0).expect("receive") {
        got.push(m);
    }
    assert_eq!(
        got,
        vec![sent[0], sent[8]],
        "only the two good samples come out"
    );
    let s = sub.stats();
    assert_eq!(s.accepted, 2);
    assert_eq!(
        s.rejects,
        RejectCounts {
            non_finite: 2,
            out_of_range: 1,
            sequence: 3,
            stale: 1
        }
    );
    assert_eq!(s.lost, 0);
}

#[test]
fn out_of_range_covers_bytes_clocks_and_per_channel_bounds() {
    let inst = Instance::new("val_range");
    let s = inst.session("v");
    let ch = Channel::ConsoleSetpointCp;
    let mut sub = s
        .subscriber::<ConsoleCommand>(ch, SubscriberOptions::new().buffer_size(64))
        .expect("sub");
    let mut publ = s.publisher::<ConsoleCommand>(ch).expect("pub");
    let good = ConsoleCommand::new(
        T0,
        [0.0, 0.0, 0.1],
        [0.0, 0.0, 1.0],
        ModeRequest::Force,
        true,
        false,
    );
    let mut seq = 0;
    let mut send = |mut m: ConsoleCommand| {
        seq += 1;
        m.set_seq(seq);
        publ.send_raw(&m).expect("send_raw");
    };
    send(ConsoleCommand { deadman: 2, ..good }); // invalid flag byte
    send(ConsoleCommand {
        mode_request: 99,
        ..good
    }); // unknown enum
    send(ConsoleCommand {
        _pad: [0, 0, 1, 0, 0],
        ..good
    }); // non-zero padding
    send(ConsoleCommand {
        tip_setpoint_m: [0.0, 0.0, 1.5],
        ..good
    }); // 1.5 m from the base
    let future = T0 + ch.bounds().max_future_ns + 1;
    send(ConsoleCommand {
        stamp: Stamp::at(future),
        ..good
    }); // from the future
    send(good);
    let mut got = Vec::new();
    while let Some(m) = sub.try_receive(T0).expect("receive") {
        got.push(m);
    }
    assert_eq!(got.len(), 1);
    assert_eq!(got[0].deadman(), Some(true));
    assert_eq!(got[0].mode_request(), Some(ModeRequest::Force));
    assert_eq!(
        sub.stats().rejects,
        RejectCounts {
            out_of_range: 5,
            ..RejectCounts::default()
        }
    );
}

#[test]
fn a_stale_sample_is_judged_by_the_callers_clock() {
    let inst = Instance::new("val_stale");
    let s = inst.session("v");
    let ch = Channel::HeartEstimate;
    let mut sub = s
        .subscriber::<HeartEstimate>(ch, SubscriberOptions::new().buffer_size(4))
        .expect("sub");
    let mut publ = s.publisher::<HeartEstimate>(ch).expect("pub");
    let e = HeartEstimate::new(T0, [0.0; 3], [0.0; 3], [0.0; 3], 0.001, 0, true, false);
    publ.send(&e).expect("send");
    publ.send(&e).expect("send");
    let deadline = ch.bounds().max_age_ns;
    // The same capture time, judged at two instants the test chooses.
    assert!(
        sub.try_receive(T0 + deadline).expect("receive").is_some(),
        "exactly at the deadline"
    );
    assert_eq!(sub.try_receive(T0 + deadline + 1).expect("receive"), None);
    assert_eq!(sub.stats().rejects.stale, 1);
}

#[test]
fn senders_refuse_what_receivers_would_reject() {
    let inst = Instance::new("val_send");
    let s = inst.session("v");
    let mut publ = s
        .publisher::<JointTorqueCommand>(Channel::D2m2ServoJf)
        .expect("pub");
    let e = publ
        .send(&JointTorqueCommand::new(
            T0,
            1,
            [0.0, f64::NAN, 0.0, 0.0, 0.0],
        ))
        .unwrap_err();
    assert_eq!(
        e,
        SendError::Invalid {
            channel: Channel::D2m2ServoJf,
            reason: Reject::NonFinite
        }
    );
    let e = publ
        .send(&JointTorqueCommand::new(T0, 1, [0.0, 0.0, 0.0, 0.0, 600.0]))
        .unwrap_err();
    assert_eq!(
        e,
        SendError::Invalid {
            channel: Channel::D2m2ServoJf,
            reason: Reject::OutOfRange
        }
    );
    // A refused message uses no sequence number.
    assert_eq!(
        publ.send(&JointTorqueCommand::new(T0, 1, [0.0; 5]))
            .expect("send")
            .seq,
        1
    );
}

#[test]
fn a_recorder_keeps_every_sample_and_a_controller_the_newest() {
    let inst = Instance::new("val_rec");
    let s = inst.session("v");
    let ch = Channel::D2m2MeasuredJs;
    let mut recorder = s
        .subscriber::<JointState>(ch, SubscriberOptions::recorder(ch))
        .expect("recorder");
    let mut control = s
        .subscriber::<JointState>(ch, SubscriberOptions::new())
        .expect("control");
    let mut publ = s.publisher::<JointState>(ch).expect("pub");
    let n = ch.settings().subscriber_max_buffer_size as u64; // a whole recorder buffer between wake-ups
    for step in 0..n {
        publ.send(&JointState::new(T0, step, [0.0; 5], [0.0; 5]))
            .expect("send");
    }
    let mut steps = Vec::new();
    // Drained a minute later: a recorder has no deadline (the control
    // subscriber would reject these as stale).
    let late = T0 + 60_000_000_000;
    while let Some(m) = recorder.try_receive(late).expect("receive") {
        steps.push(m.step);
    }
    assert_eq!(steps, (0..n).collect::<Vec<_>>(), "every sample, in order");
    assert_eq!(recorder.stats().lost, 0);

    let latest = control
        .receive_latest(T0)
        .expect("receive")
        .expect("a sample");
    assert_eq!(latest.step, n - 1, "the controller sees the newest");
    // Its first sample starts its count (it cannot know what came before).
    assert_eq!((control.stats().accepted, control.stats().lost), (1, 0));
    for step in n..n + 3 {
        publ.send(&JointState::new(T0, step, [0.0; 5], [0.0; 5]))
            .expect("send");
    }
    assert_eq!(
        control.receive_latest(T0).expect("receive").map(|m| m.step),
        Some(n + 2)
    );
    let st = control.stats();
    assert_eq!(
        (st.accepted, st.lost),
        (2, 2),
        "the overwritten ones are counted as lost"
    );
    while recorder.try_receive(T0).expect("receive").is_some() {}

    // One more than the recorder's buffer: the oldest is dropped, and counted.
    for step in 0..=n {
        publ.send(&JointState::new(T0, step, [0.0; 5], [0.0; 5]))
            .expect("send");
    }
    let mut count = 0;
    while recorder.try_receive(T0).expect("receive").is_some() {
        count += 1;
    }
    assert_eq!(count, n);
    assert_eq!(recorder.stats().lost, 1);
}
