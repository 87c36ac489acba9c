//! Sessions with different prefixes share nothing; a custom root works.

mod common;

use std::time::Duration;

use beatforce_ipc::*;
use common::Instance;

const T0: u64 = 9_000_000_000;

#[test]
fn sessions_with_different_prefixes_do_not_see_each_other() {
    let a_inst = Instance::new("iso_a");
    let b_inst = Instance::new("iso_b");
    let a = a_inst.session("a");
    let b = b_inst.session("b");
    let ch = Channel::D2m2MeasuredJs;

    let mut a_sub = a
        .subscriber::<JointState>(ch, SubscriberOptions::new())
        .expect("a sub");
    let mut b_sub = b
        .subscriber::<JointState>(ch, SubscriberOptions::new())
        .expect("b sub");
    let mut a_pub = a.publisher::<JointState>(ch).expect("a pub");
    // B may have its own publisher on the "same" channel: it is another instance.
    let mut b_pub = b
        .publisher::<JointState>(ch)
        .expect("b pub, no ChannelBusy");
    assert_eq!(a_pub.subscriber_count(), 1);
    assert_eq!(b_sub.publisher_count(), 1);

    a_pub
        .send(&JointState::new(T0, 1, [0.0; 5], [0.0; 5]))
        .expect("send");
    assert_eq!(
        a_sub.wait_for(Duration::from_secs(5)).expect("wait"),
        WaitOutcome::Ready
    );
    assert_eq!(a_sub.try_receive(T0).expect("rx").map(|m| m.step), Some(1));
    assert_eq!(
        b_sub.wait_for(Duration::from_millis(100)).expect("wait"),
        WaitOutcome::TimedOut
    );
    assert_eq!(b_sub.try_receive(T0).expect("rx"), None);

    b_pub
        .send(&JointState::new(T0, 2, [0.0; 5], [0.0; 5]))
        .expect("send");
    assert_eq!(b_sub.try_receive(T0).expect("rx").map(|m| m.step), Some(2));
    assert_eq!(a_sub.try_receive(T0).expect("rx"), None);

    let names = |s: &Session| -> Vec<Option<String>> {
        s.scan_nodes()
            .expect("scan")
            .nodes
            .into_iter()
            .map(|n| n.name)
            .collect()
    };
    assert_eq!(names(&a), vec![Some("a".to_owned())]);
    assert_eq!(names(&b), vec![Some("b".to_owned())]);
}

#[test]
fn a_custom_root_path_holds_the_session_files() {
    let inst = Instance::new("iso_root");
    let root = std::env::temp_dir().join(format!("bf_ipc_root_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    {
        let cfg = SessionConfig::new(inst.prefix.clone())
            .node_name("r")
            .root_path(&root);
        let s = Session::open(&cfg).expect("session");
        let mut sub = s
            .subscriber::<Heartbeat>(
                Channel::Heartbeat(ProcessKind::Recorder),
                SubscriberOptions::new(),
            )
            .expect("sub");
        let mut hb = s.heartbeat_publisher(ProcessKind::Recorder).expect("hb");
        hb.beat(T0, ProcessState::Running).expect("beat");
        assert_eq!(
            sub.try_receive(T0).expect("rx").map(|h| h.kind()),
            Some(Some(ProcessKind::Recorder))
        );
        assert!(root.join("services").is_dir() && root.join("nodes").is_dir());
        assert_eq!(s.scan_nodes().expect("scan").nodes.len(), 1);
    }
    let _ = std::fs::remove_dir_all(&root);
}

/// Safety requirement SAF-ACCESS-1 (docs/SAFETY.md): only the session's
/// user can reach its channels. Every file a session creates is owner-only
/// from its creation; iceoryx2's world-writable `…global_mgmt` segment is
/// never made, and once every port and node is gone nothing of the prefix
/// remains.
#[test]
fn every_file_of_a_live_session_is_owner_only() {
    let inst = Instance::new("iso_perm");
    {
        let a = inst.session("a");
        let b = inst.session("b");
        let mut sub = b
            .subscriber::<Heartbeat>(
                Channel::Heartbeat(ProcessKind::Recorder),
                SubscriberOptions::new(),
            )
            .expect("sub");
        let mut hb = a.heartbeat_publisher(ProcessKind::Recorder).expect("hb");
        hb.beat(T0, ProcessState::Running).expect("beat");
        assert!(sub.try_receive(T0).expect("rx").is_some());
        let files = beatforce_ipc::session_files(&inst.prefix, None);
        assert!(files.len() > 4, "{files:?}");
        assert!(
            !files
                .iter()
                .any(|p| p.to_string_lossy().contains("global_mgmt")),
            "{files:?}"
        );
        let exposed = beatforce_ipc::exposed_session_files(&inst.prefix, None);
        assert!(exposed.is_empty(), "{exposed:?}");
    }
    let left = beatforce_ipc::session_files(&inst.prefix, None);
    assert!(left.is_empty(), "{left:?}");
}
