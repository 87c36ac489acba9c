//! `ControlLoop::step`, the force-controller process's per-tick code (and
//! `beatforce replay`'s), never touches the heap: a counting global
//! allocator watches this thread while the loop runs a simulated plant
//! tick by tick, on the force path (`paper-fig7`, through the heart motion)
//! and on the console path (`console-contact`: approach, contact, the
//! tangential move, 4 N, retract), with every heart feed and both sources of
//! the desired force, then through the fault paths (stale and missing
//! inputs, deadman released, the force guard).
//!
//! Only `step` is measured: the plant, the tracker and the estimator that
//! make the tick's messages run outside the markers (the estimator's own
//! per-step methods have their test in `libs/estimate/tests/no_alloc.rs`).

use std::hint::black_box;

use beatforce_app::{ControlLoop, DesiredForce, HeartFeed, TickInputs, TickOutput};
use beatforce_d2m2::{D2m2, Vector5};
use beatforce_estimate::{EstimatorConfig, HeartEstimator, estimator_by_name};
use beatforce_heart::{HeartSource, TrackerConfig};
use beatforce_ipc::{
    ConsoleCommand, ControllerMode, HeartEstimate, HeartTruth, JointState, ModeRequest, TipWrench,
};
use beatforce_sim::console::ConsoleInput;
use beatforce_sim::{
    Scenario, Simulation, console_timeline, tick_ns, tick_time_s, tracking_emulation,
};

use beatforce_testkit::{CountingAllocator, measured};

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

/// Ticks run before counting starts (first-tick paths, lazy statics).
const WARM_UP_TICKS: usize = 100;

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

fn robot() -> D2m2 {
    D2m2::default_model().unwrap()
}

/// The machine's request on the wire (what the console process sends).
fn wire_request(m: beatforce_control::ModeRequest) -> ModeRequest {
    use beatforce_control::ModeRequest as M;
    match m {
        M::NoChange => ModeRequest::NoChange,
        M::Idle => ModeRequest::Idle,
        M::Position => ModeRequest::Position,
        M::Force => ModeRequest::Force,
        M::Reset => ModeRequest::Reset,
    }
}

/// What one closed-loop run through `ControlLoop` showed.
struct Run {
    /// Ticks counted (after the warm-up).
    measured_ticks: usize,
    /// Heap operations inside `ControlLoop::step` over those ticks.
    heap_operations: u64,
    /// Every mode the published state went through, in order.
    modes: Vec<ControllerMode>,
    /// The loop, for its counters and the fault ticks.
    cl: ControlLoop,
    /// The last joint state (for the fault ticks).
    last_js: JointState,
}

/// `ControlLoop` of `sc` with `feed` and `desired` against the simulated
/// plant for the whole scenario: the driver's messages (joint state,
/// wrench, truth) of every tick, the estimator's message (`feed` Estimate:
/// fourier-ekf on the emulated tracking, as the estimator process
/// publishes it) and the console's (the scenario's script on the console
/// path, a held 4 N command on the force path).
fn closed_loop(sc: &Scenario, feed: HeartFeed, desired: DesiredForce) -> Run {
    let robot = robot();
    let source = HeartSource::load(&sc.heart.source, sc.seed).unwrap();
    let sim = Simulation::new(sc, &robot).unwrap();
    let mut world = sim.world(source.truth());
    let mut cl = ControlLoop::new(sc, &robot, feed, desired, 0.25).unwrap();
    let tracker_config = TrackerConfig {
        seed: sc.seed,
        ..TrackerConfig::default()
    };
    let mut tracker = source
        .tracked()
        .map(|tracked| tracking_emulation(sc, source.truth(), tracked, tracker_config).unwrap());
    let estimator = estimator_by_name("fourier-ekf", &EstimatorConfig::default()).unwrap();
    let mut est_state = estimator.initial_state();
    let mut script = console_timeline(sc, &robot).unwrap();

    let mut heap_operations = 0;
    let mut modes: Vec<ControllerMode> = Vec::new();
    let mut last_js = JointState::new(0, 0, [0.0; 5], [0.0; 5]);
    for n in 0..world.steps() {
        let s = world.sense();
        let ns = tick_ns(sc, n);
        let t = tick_time_s(sc, n);
        let js = JointState::new(ns, n as u64, s.q_rad.into(), s.qd_rad_s.into());
        let cf = TipWrench::new(ns, n as u64, s.measured_n.into());
        let truth = HeartTruth::new(
            ns,
            s.heart.position_m.into(),
            s.heart.velocity_m_s.into(),
            s.heart.acceleration_m_s2.into(),
        );
        let estimate = match (feed, tracker.as_mut()) {
            (HeartFeed::Estimate, Some(tracker)) => {
                while let Some(sample) = tracker.poll(t) {
                    estimator.update(&mut est_state, &sample);
                }
                let e = estimator.estimate(&est_state, t);
                let mut m = HeartEstimate::new(
                    ns,
                    e.motion.position_m.into(),
                    e.motion.velocity_m_s.into(),
                    e.motion.acceleration_m_s2.into(),
                    0.0,
                    0,
                    e.converged,
                    e.tracking_stale,
                );
                m.stamp.seq = n as u64 + 1;
                Some(m)
            }
            _ => None,
        };
        let mut console = match script.as_mut() {
            Some(script) => {
                let f = script.command(t);
                ConsoleCommand::new(
                    ns,
                    f.tip_setpoint_m,
                    f.desired_force_n,
                    wire_request(f.mode),
                    f.deadman,
                    f.clutch,
                )
            }
            None => ConsoleCommand::new(ns, [0.0; 3], [4.0; 3], ModeRequest::Force, true, false),
        };
        console.stamp.seq = n as u64 + 1;
        let inputs = TickInputs {
            js: &js,
            cf: &cf,
            truth: Some(&truth),
            estimate: estimate.as_ref(),
            console: Some(&console),
        };
        let (out, ops): (TickOutput, u64) = measured(|| cl.step(&inputs));
        if n >= WARM_UP_TICKS {
            heap_operations += ops;
        }
        let mode = out.state.mode().unwrap();
        if modes.last() != Some(&mode) {
            modes.push(mode);
        }
        world
            .apply(&Vector5::from(black_box(out.command).tau_nm))
            .unwrap();
        last_js = js;
    }
    Run {
        measured_ticks: world.steps() - WARM_UP_TICKS,
        heap_operations,
        modes,
        cl,
        last_js,
    }
}

/// After a run: ticks with the estimate stale, the truth, console and
/// estimate missing, the deadman released, then 30 N pushing the tool out
/// (the guard trips and retracts, then holds). The heap operations of
/// these ticks' steps, and whether the guard's modes were published.
fn fault_ticks(cl: &mut ControlLoop, from: &JointState) -> (u64, bool) {
    let mut ops_total = 0;
    let mut guard_modes = false;
    for k in 0..2_000u64 {
        let n = from.step + 1 + k;
        let ns = from.stamp.capture_ns + (k + 1) * 700_000;
        let js = JointState::new(ns, n, from.q_rad, from.qd_rad_s);
        let force = if k >= 1_000 {
            [-30.0, -30.0, 30.0]
        } else {
            [0.0, 0.0, -1.0]
        };
        let cf = TipWrench::new(ns, n, force);
        let truth = HeartTruth::new(ns, [0.0; 3], [0.0; 3], [0.0; 3]);
        // Older than the 5 ms / 50 ms deadlines for the first 500 ticks.
        let stale_est = HeartEstimate::new(
            ns - 10_000_000,
            [0.0; 3],
            [0.0; 3],
            [0.0; 3],
            0.0,
            0,
            true,
            false,
        );
        let stale_cmd = ConsoleCommand::new(
            ns - 100_000_000,
            [0.0; 3],
            [2.0; 3],
            ModeRequest::Force,
            true,
            false,
        );
        let released =
            ConsoleCommand::new(ns, [0.0; 3], [2.0; 3], ModeRequest::Position, false, false);
        let inputs = match k {
            0..250 => TickInputs {
                js: &js,
                cf: &cf,
                truth: Some(&truth),
                estimate: Some(&stale_est),
                console: Some(&stale_cmd),
            },
            250..500 => TickInputs {
                js: &js,
                cf: &cf,
                truth: None,
                estimate: None,
                console: None,
            },
            _ => TickInputs {
                js: &js,
                cf: &cf,
                truth: Some(&truth),
                estimate: None,
                console: Some(&released),
            },
        };
        let (out, ops) = measured(|| cl.step(&inputs));
        ops_total += ops;
        guard_modes |= matches!(
            out.state.mode(),
            Some(ControllerMode::GuardRetract | ControllerMode::GuardHold)
        );
        black_box(out);
    }
    (ops_total, guard_modes)
}

fn check(name: &str, mut run: Run) -> Run {
    assert!(run.measured_ticks > 1_000, "{name}");
    assert_eq!(
        run.heap_operations, 0,
        "{name}: {} heap operations in {} ticks of ControlLoop::step",
        run.heap_operations, run.measured_ticks
    );
    let last = run.last_js;
    let (ops, guard) = fault_ticks(&mut run.cl, &last);
    assert_eq!(ops, 0, "{name}: {ops} heap operations in the fault ticks");
    assert!(guard, "{name}: the guard's path was exercised");
    run
}

#[test]
fn the_force_path_never_allocates() {
    // Into the heart motion (it starts at 3 s) and the 8 N pulses (6.5 s).
    let sc = scenario("paper-fig7", 8.0);
    for (feed, desired) in [
        (HeartFeed::Truth, DesiredForce::Scenario),
        (HeartFeed::Estimate, DesiredForce::Console),
        (HeartFeed::None, DesiredForce::Scenario),
    ] {
        let name = format!("paper-fig7 {feed:?} {desired:?}");
        let run = check(&name, closed_loop(&sc, feed, desired));
        assert!(!run.cl.is_hybrid());
        assert_eq!(run.modes[0], ControllerMode::Force, "{name}");
        if feed == HeartFeed::Estimate {
            assert!(
                run.cl.estimate_usable_at_step().is_some(),
                "{name}: the estimate became usable (the gate faded it in)"
            );
        }
    }
}

#[test]
fn the_console_path_never_allocates() {
    // The whole task: approach, contact at 2 N, the slide, 4 N, retract.
    let sc = scenario("console-contact", 24.0);
    for (feed, desired) in [
        (HeartFeed::Truth, DesiredForce::Console),
        (HeartFeed::Estimate, DesiredForce::Console),
        (HeartFeed::Truth, DesiredForce::Scenario),
    ] {
        let name = format!("console-contact {feed:?} {desired:?}");
        let run = check(&name, closed_loop(&sc, feed, desired));
        assert!(run.cl.is_hybrid());
        for mode in [
            ControllerMode::Approach,
            ControllerMode::Contact,
            ControllerMode::Retract,
        ] {
            assert!(
                run.modes.contains(&mode),
                "{name}: {mode:?} in {:?}",
                run.modes
            );
        }
        if feed == HeartFeed::Estimate {
            assert!(run.cl.estimate_usable_at_step().is_some(), "{name}");
        }
    }
}

#[test]
fn the_counter_sees_allocations() {
    let ((), ops) = measured(|| {
        black_box(vec![1u8; 64]);
    });
    assert!(
        ops >= 2,
        "a Vec's allocation and release must be seen: {ops}"
    );
}
