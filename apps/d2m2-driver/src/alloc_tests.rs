//! The driver's servo loop allocates nothing of its own: a counting global
//! allocator watches this thread while the per-tick functions of the
//! real-time loop run against a real iceoryx2 session (a unique prefix,
//! removed afterwards) — `sense_and_publish` (the simulated backend sensed,
//! heart truth, wrench and joint state sent), the wait for the command and
//! `take_commands`, the `CommandPolicy`, the hold torque, `apply` (the plant
//! advanced, the console task's meter fed), `take_states`,
//! `sleep_to_deadline`, the heartbeat and the timing histograms — on the
//! force path (`paper-fig7`) and the console path (`console-contact`, whose
//! controller states feed the task metrics). The force controller's side
//! (`ControlLoop` on the received messages, its command and state sent) runs
//! on the same thread outside the markers; every 500 ticks it withholds five
//! commands (repeat, then hold) and sends the last of them late, while the
//! driver sleeps to its next deadline (counted as late).
//!
//! Deterministic: the ticks are stamped with simulated time, the policy
//! runs on it and messages are validated at the tick's stamp, so the path
//! through the loop does not depend on how busy the machine is.
//!
//! iceoryx2 0.10 itself allocates: `Publisher::loan_uninit` wraps every
//! loaned sample's bookkeeping in an `Rc` (`ChunkMutSharedState::new`),
//! released when the sample is sent — two heap operations per published
//! sample, inside iceoryx2, with no API that avoids them. Receiving
//! allocates nothing. The test measures the cost of one `send` and asserts
//! that a tick's heap operations are exactly that cost times the samples
//! the tick published: zero of the driver's own.

use super::*;
use beatforce_app::{ControlLoop, DesiredForce, HeartFeed, TickInputs};

use beatforce_testkit::{CountingAllocator, TestPrefix, measured};

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

/// Ticks run before counting starts.
const WARM_UP_TICKS: u64 = 100;
/// The controller withholds its commands for `WITHHELD` ticks every
/// `WITHHOLD_EVERY` ticks (more than `hold_after_missed`: repeat, then hold).
const WITHHOLD_EVERY: u64 = 500;
const WITHHELD: u64 = 5;

/// The heap operations of one `Publisher::send` (iceoryx2's loan), after a
/// warm-up.
fn send_cost(prefix: &str) -> u64 {
    let session = beatforce_app::open_session(prefix, "probe", false).unwrap();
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

/// A bundled scenario cut to `duration_s`, its heart recording (if any)
/// found from the workspace root.
fn scenario(name: &str, duration_s: f64) -> Scenario {
    let mut s = Scenario::bundled(name).unwrap().unwrap();
    s.duration_s = duration_s;
    if s.heart.source.starts_with("recordings/") {
        s.heart.source = format!("{}/../../{}", env!("CARGO_MANIFEST_DIR"), s.heart.source);
    }
    s
}

/// What one run of the loop showed.
struct LoopRun {
    /// Heap operations inside the driver's ticks (after the warm-up).
    heap_operations: u64,
    /// Samples the driver published over those ticks.
    published: u64,
    ticks: u64,
    misses: u64,
    held: u64,
    /// Late answers counted (or, on a busy machine, rejected as stale).
    late: u64,
    latency_count: bool,
    /// The console task's metrics, if the scenario has a console.
    task: Option<(beatforce_sim::ContactMetrics, u64)>,
}

/// The driver's real-time tick sequence over the whole scenario `sc`,
/// against a force controller on the same thread.
fn driver_loop(sc: &Scenario, tag: &str) -> LoopRun {
    let prefix = TestPrefix::new(&format!("dra{tag}"));
    let cfg = DriverConfig::default();
    let robot = D2m2::default_model().unwrap();
    let heart = HeartSource::load(&sc.heart.source, sc.seed).unwrap();
    let sim = Simulation::new(sc, &robot).unwrap();
    let mut hw = SimBackend::new(&sim, heart.truth());

    // The force controller.
    let peer = beatforce_app::open_session(&prefix.0, "force_controller", false).unwrap();
    let mut js_sub = peer
        .subscriber::<JointState>(Channel::D2m2MeasuredJs, SubscriberOptions::new())
        .unwrap();
    let mut cf_sub = peer
        .subscriber::<TipWrench>(Channel::D2m2MeasuredCf, SubscriberOptions::new())
        .unwrap();
    let mut truth_sub = peer
        .subscriber::<HeartTruth>(Channel::HeartMeasuredCp, SubscriberOptions::new())
        .unwrap();
    let mut jf_pub = peer
        .publisher::<JointTorqueCommand>(Channel::D2m2ServoJf)
        .unwrap();
    let mut state_pub = peer
        .publisher::<ControllerState>(Channel::ControllerOperatingState)
        .unwrap();
    let mut cl =
        ControlLoop::new(sc, &robot, HeartFeed::Truth, DesiredForce::Scenario, 0.25).unwrap();

    // The driver, as `run` makes it.
    let session = beatforce_app::open_session(&prefix.0, "d2m2_driver", false).unwrap();
    let mut beat = Beat::new(&session, ProcessKind::D2m2Driver).unwrap();
    let mut ports = Ports {
        heart: session
            .publisher::<HeartTruth>(Channel::HeartMeasuredCp)
            .unwrap(),
        cf: session
            .publisher::<TipWrench>(Channel::D2m2MeasuredCf)
            .unwrap(),
        js: session
            .publisher::<JointState>(Channel::D2m2MeasuredJs)
            .unwrap(),
        jf: session
            .subscriber::<JointTorqueCommand>(Channel::D2m2ServoJf, SubscriberOptions::new())
            .unwrap(),
        state: session
            .subscriber::<ControllerState>(
                Channel::ControllerOperatingState,
                SubscriberOptions::new().buffer_size(64),
            )
            .unwrap(),
        state_step: None,
    };
    let mut timing = Timing::new();
    let mut out = Outcome::default();
    let mut policy = CommandPolicy::new(cfg.hold_after_missed, cfg.command_timeout_s, 0);
    let period_ns = tick_ns(sc, 1);
    let mut last_tau = Vector5::zeros();
    hw.enable().unwrap();

    let published = |ports: &Ports, beat: &Beat| {
        ports.heart.sent() + ports.cf.sent() + ports.js.sent() + beat.sent()
    };
    let mut run = LoopRun {
        heap_operations: 0,
        published: 0,
        ticks: 0,
        misses: 0,
        held: 0,
        late: 0,
        latency_count: false,
        task: None,
    };
    let mut withheld: Option<JointTorqueCommand> = None;
    for n in 0..hw.steps() as u64 {
        let before = published(&ports, &beat);
        // Simulated stamps (the real loop stamps CLOCK_MONOTONIC): validation
        // then passes or fails the same way however busy the machine is.
        let t_n_ns = n * period_ns;
        let stamp_ns = t_n_ns;

        // The driver: sense and publish tick n.
        let (state, ops_sense) = measured(|| {
            timing.tick_started(Instant::now());
            sense_and_publish(&mut hw, &mut ports, n, stamp_ns, &mut timing).unwrap()
        });
        let (q, qd) = state;

        // The controller answers tick n (or withholds, then answers late).
        let js = js_sub.try_receive(stamp_ns).unwrap().unwrap();
        let cf = cf_sub.try_receive(stamp_ns).unwrap().unwrap();
        let truth = truth_sub.try_receive(stamp_ns).unwrap().unwrap();
        let answer = cl.step(&TickInputs {
            js: &js,
            cf: &cf,
            truth: Some(&truth),
            estimate: None,
            console: None,
        });
        if n % WITHHOLD_EVERY >= WITHHOLD_EVERY - WITHHELD {
            withheld = Some(answer.command);
        } else {
            jf_pub.send(&answer.command).unwrap();
        }
        state_pub.send(&answer.state).unwrap();

        // The driver: the command, the policy, the torque, the plant.
        let ((cmd, source), ops_apply) = measured(|| {
            ports.jf.wait_until(Instant::now()).unwrap();
            let controller_left = ports.jf.publisher_count() == 0;
            let cmd = take_commands(&mut ports.jf, stamp_ns, n, true, &mut timing).unwrap();
            let source = match &cmd {
                Some(_) => policy.arrived(n, t_n_ns),
                None => policy.missed(n, t_n_ns),
            };
            let tau = match (source, &cmd) {
                (Source::Command, Some(c)) => {
                    last_tau = Vector5::from(c.tau_nm);
                    last_tau
                }
                (Source::RepeatLast, _) => last_tau,
                (Source::Hold, _) => hw.gravity_torque(&q) - qd * cfg.hold_damping_nm_s_per_rad,
                (Source::Disabled, _) | (Source::Command, None) => Vector5::zeros(),
            };
            let degraded = policy.degraded();
            beat.tick(if degraded {
                ProcessState::Degraded
            } else {
                ProcessState::Running
            })
            .unwrap();
            assert!(apply(&mut hw, sc, n, &tau, &mut out), "{:?}", out.stopped);
            take_states(&mut hw, &mut ports, stamp_ns).unwrap();
            (cmd, (source, controller_left))
        });

        // After a withheld stretch, its last command arrives late, while
        // the driver sleeps to the next deadline.
        if cmd.is_some()
            && let Some(mut late) = withheld.take()
        {
            // Stamped now: `sleep_to_deadline` validates at the clock.
            late.stamp.capture_ns = monotonic_now_ns();
            jf_pub.send(&late).unwrap();
        }
        let ((), ops_sleep) = measured(|| {
            if cmd.is_some() {
                sleep_to_deadline(&mut ports, Instant::now(), n, &mut timing).unwrap();
            }
        });
        assert!(!source.1, "the controller is connected");
        if n >= WARM_UP_TICKS {
            run.heap_operations += ops_sense + ops_apply + ops_sleep;
            run.published += published(&ports, &beat) - before;
        }
        run.ticks += 1;
    }
    run.misses = policy.misses();
    run.held = policy.held_steps();
    // A late answer that went stale before it was taken (this thread
    // preempted for more than the channel's 5 ms) is rejected, not late.
    run.late = timing.late_commands + ports.jf.stats().rejects.stale;
    run.latency_count = timing.latency.summary().max > 0.0;
    run.task = hw.task_metrics();
    assert_eq!(policy.disabled_at(), None);
    run
}

fn check(name: &str, cost: u64, run: &LoopRun) {
    assert_eq!(
        run.heap_operations,
        cost * run.published,
        "{name}: {} heap operations in {} ticks that published {} samples",
        run.heap_operations,
        run.ticks - WARM_UP_TICKS,
        run.published
    );
    // Three samples per tick and a heartbeat every 100 ms.
    assert!(run.published >= 3 * (run.ticks - WARM_UP_TICKS), "{name}");
    let withheld = run.ticks / WITHHOLD_EVERY * WITHHELD;
    assert_eq!(run.misses, withheld, "{name}: the withheld commands missed");
    assert!(run.held > 0, "{name}: the hold torque was applied");
    let stretches = run.ticks / WITHHOLD_EVERY;
    assert_eq!(
        run.late, stretches,
        "{name}: one late answer after each stretch"
    );
    assert!(run.latency_count, "{name}: latencies recorded");
}

#[test]
fn the_driver_loop_allocates_nothing_but_iceoryx2s_loans() {
    let probe = TestPrefix::new("dracost");
    let cost = send_cost(&probe.0);
    assert_eq!(
        cost, 2,
        "iceoryx2 0.10: one Rc per loaned sample, allocated and released"
    );

    let fig7 = driver_loop(&scenario("paper-fig7", 8.0), "fig7");
    check("paper-fig7", cost, &fig7);
    assert!(fig7.task.is_none());

    // The whole console task: approach, contact, the slide, 4 N, retract.
    let console = driver_loop(&scenario("console-contact", 24.0), "cons");
    check("console-contact", cost, &console);
    let (metrics, unmatched) = console.task.expect("a console scenario's task metrics");
    assert_eq!(unmatched, 0);
    assert!(metrics.contact_ticks > 1000, "{metrics:?}");
    assert!(metrics.transitions.len() >= 3, "{metrics:?}");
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
