//! The estimation loop allocates nothing of its own: a counting global
//! allocator watches this thread while the process's per-tick work runs
//! against a real iceoryx2 session (a unique prefix, removed afterwards) —
//! the tracker status taken with `StepFollower::next`,
//! `Estimating::on_status` (tracking samples received and fed to the
//! estimator, the estimate made, bounded and sent on `heart/estimate`) and
//! the heartbeat — for every estimator, in lockstep and in real time. The
//! tracker's side (samples at 25 Hz, 50 ms late, and the status closing
//! each tick) and the controller's side (receiving the estimates) run on
//! the same thread, outside the markers.
//!
//! iceoryx2 0.10 itself allocates: `Publisher::loan_uninit` wraps every
//! loaned sample's bookkeeping in an `Rc` (`ChunkMutSharedState::new`),
//! released when the sample is sent — two heap operations per published
//! sample, inside iceoryx2, with no API that avoids them (`send_copy` loans
//! the same way). Receiving allocates nothing. The test therefore measures
//! the cost of one `send` and asserts that a tick's heap operations are
//! exactly that cost times the samples the tick published: zero of the
//! product's own.

use super::*;
use beatforce_app::Tick;
use beatforce_estimate::ESTIMATOR_NAMES;
use beatforce_ipc::HeartTruth;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use beatforce_testkit::{CountingAllocator, TestPrefix, measured};

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

/// Ticks run before counting starts.
const WARM_UP_TICKS: u64 = 100;
/// 14 s of 0.7 ms ticks: the Fourier EKF converges within it.
const TICKS: u64 = 20_000;
/// Ticks between tracking frames (25 Hz at 0.7 ms, rounded).
const FRAME_TICKS: u64 = 57;
/// The tracking latency, ns.
const LATENCY_NS: u64 = 50_000_000;

/// A 1.2 Hz beat with a harmonic, m.
fn heart_m(t_s: f64) -> [f64; 3] {
    let th = std::f64::consts::TAU * 1.2 * t_s;
    [
        2e-3 * th.cos() + 0.5e-3 * (2.0 * th).cos(),
        1e-3 * (th + 1.0).cos(),
        3e-3 * (th + 2.0).cos() + 0.3e-3 * (3.0 * th).sin(),
    ]
}

/// The heap operations of one `Publisher::send` (iceoryx2's loan), after a
/// warm-up, on a channel of `session`.
fn send_cost(session: &beatforce_ipc::Session) -> u64 {
    let mut probe = session
        .publisher::<HeartTruth>(Channel::HeartMeasuredCp)
        .unwrap();
    let msg = HeartTruth::new(1, [0.0; 3], [0.0; 3], [0.0; 3]);
    for _ in 0..10 {
        probe.send(&msg).unwrap();
    }
    let costs: Vec<u64> = (0..10)
        .map(|_| measured(|| probe.send(&msg).unwrap()).1)
        .collect();
    assert!(costs.iter().all(|c| *c == costs[0]), "{costs:?}");
    costs[0]
}

/// What one run of the loop showed.
struct LoopRun {
    /// Heap operations inside the loop's ticks (after the warm-up).
    heap_operations: u64,
    /// Samples the loop published over those ticks (estimates, heartbeats).
    published: u64,
    /// Ticks handled; (real time) ticks whose status was not taken in
    /// time (a busy machine: stale, or later than the wait).
    handled: u64,
    missed: u64,
    /// Estimates the controller's side received.
    received: u64,
    counts: Counts,
}

/// `TICKS` ticks of the estimator process's loop with the estimator
/// `name`, in lockstep or in real time.
fn estimation_loop(name: &str, lockstep: bool) -> LoopRun {
    let tag = format!("{}{}", &name.replace('-', "")[..4], u8::from(lockstep));
    let prefix = TestPrefix::new(&format!("hea{tag}"));
    let scenario = Scenario::bundled("paper-fig7").unwrap().unwrap();
    let tracking = TrackingArgs {
        estimator: name.into(),
        rate_hz: 25.0,
        latency_ms: 50.0,
        noise_mm: None,
        dropout: 0.0,
        blend_s: 0.25,
    };
    let estimator = tracking.estimator().unwrap();

    // The tracker and the controller.
    let peer = beatforce_app::open_session(&prefix.0, "davinci_tracker", lockstep).unwrap();
    let mut sample_pub = peer
        .publisher::<TrackingSample>(Channel::DavinciMeasuredCp)
        .unwrap();
    let mut status_pub = peer
        .publisher::<TrackerStatus>(Channel::DavinciOperatingState)
        .unwrap();
    let mut est_sub = peer
        .subscriber::<HeartEstimate>(Channel::HeartEstimate, SubscriberOptions::new())
        .unwrap();

    // The estimator process's ports, as `run` makes them.
    let session = beatforce_app::open_session(&prefix.0, "heart_estimator", lockstep).unwrap();
    let mut beat = Beat::new(&session, ProcessKind::HeartEstimator).unwrap();
    let cp = Channel::DavinciMeasuredCp;
    let cp_bounds = cp
        .bounds()
        .with_max_age_ns(cp.bounds().max_age_ns + LATENCY_NS);
    let samples = session
        .subscriber::<TrackingSample>(
            cp,
            SubscriberOptions::new()
                .buffer_size(cp.settings().subscriber_max_buffer_size)
                .bounds(cp_bounds),
        )
        .unwrap();
    let mut statuses = StepFollower::<TrackerStatus>::on(
        &session,
        Channel::DavinciOperatingState,
        "tracker status of tick",
        lockstep,
        tick_ns(&scenario, 1),
    )
    .unwrap();
    let est_pub = session
        .publisher::<HeartEstimate>(Channel::HeartEstimate)
        .unwrap();
    let mut tick = Estimating {
        lockstep,
        samples,
        est_pub,
        est_bounds: Channel::HeartEstimate.bounds(),
        estimator: &estimator,
        state: estimator.initial_state(),
        counts: Counts::default(),
    };
    let stop = AtomicBool::new(false);

    let mut run = LoopRun {
        heap_operations: 0,
        published: 0,
        handled: 0,
        missed: 0,
        received: 0,
        counts: Counts::default(),
    };
    let mut sent = 0u64;
    for n in 0..TICKS {
        // The tracker's part of tick n: a frame every 40 ms, captured
        // 50 ms before the tick, then the status that closes the tick.
        let s_n = if lockstep {
            tick_ns(&scenario, n as usize)
        } else {
            monotonic_now_ns()
        };
        if n % FRAME_TICKS == 0 && s_n >= LATENCY_NS {
            let t_capture = tick_time_s(&scenario, n as usize) - LATENCY_NS as f64 * 1e-9;
            sample_pub
                .send(&TrackingSample::new(
                    s_n - LATENCY_NS,
                    heart_m(t_capture),
                    true,
                ))
                .unwrap();
            sent += 1;
        }
        status_pub
            .send(&TrackerStatus::new(s_n, n, sent, sent, 0))
            .unwrap();

        // The estimator's part: what `follow` does per message.
        let published_before = tick.est_pub.sent() + beat.sent();
        let (handled, ops) = measured(|| -> Result<bool> {
            beat.tick(ProcessState::Running)?;
            match statuses.next(&stop, Duration::from_millis(20))? {
                Tick::State(status) => tick.on_status(&scenario, &status, n).map(|()| true),
                Tick::Idle if !lockstep => Ok(false),
                other => bail!("tick {n}: {other:?}"),
            }
        });
        if handled.unwrap() {
            run.handled += 1;
        } else {
            run.missed += 1;
        }
        if n >= WARM_UP_TICKS {
            run.heap_operations += ops;
            run.published += tick.est_pub.sent() + beat.sent() - published_before;
        }

        // The controller's part.
        let now_ns = if lockstep { s_n } else { monotonic_now_ns() };
        while let Some(e) = est_sub.try_receive(now_ns).unwrap() {
            assert!(e.stamp.capture_ns <= s_n);
            run.received += 1;
        }
    }
    assert_eq!(
        tick.est_pub.sent(),
        run.handled,
        "{name}: one estimate per tick"
    );
    run.counts = tick.counts;
    run
}

#[test]
fn the_estimation_loop_allocates_nothing_but_iceoryx2s_loans() {
    let prefix = TestPrefix::new("heacost");
    let cost = send_cost(&beatforce_app::open_session(&prefix.0, "probe", false).unwrap());
    assert_eq!(
        cost, 2,
        "iceoryx2 0.10: one Rc per loaned sample, allocated and released"
    );
    for (name, lockstep) in ESTIMATOR_NAMES
        .iter()
        .map(|n| (*n, true))
        .chain([("fourier-ekf", false)])
    {
        let run = estimation_loop(name, lockstep);
        let mode = if lockstep { "lockstep" } else { "real time" };
        assert_eq!(
            run.heap_operations,
            cost * run.published,
            "{name}, {mode}: {} heap operations in {} ticks that published {} samples",
            run.heap_operations,
            TICKS - WARM_UP_TICKS,
            run.published
        );
        assert!(run.handled > 0, "{name}, {mode}");
        if lockstep {
            // Deterministic: every tick, every frame, every estimate.
            assert_eq!((run.handled, run.missed), (TICKS, 0), "{name}");
            assert_eq!(run.received, TICKS, "{name}");
            assert_eq!(run.counts.updates, run.counts.received, "{name}");
            assert!(run.counts.updates > 300, "{name}");
            assert!(
                run.counts.converged_at_s.is_some(),
                "{name}: the estimate converged within the run"
            );
            assert_eq!(run.counts.unusable, 0, "{name}");
        }
    }
}

#[test]
fn the_counter_sees_allocations() {
    let ((), ops) = measured(|| {
        std::hint::black_box(vec![1u8; 64]);
    });
    assert!(
        ops >= 2,
        "a Vec's allocation and release must be seen: {ops}"
    );
}
