//! One tick of the force-controller process's code, `ControlLoop::step`,
//! from the session messages of a closed loop recorded in process (the
//! driver's joint state, wrench and heart truth, the console's command):
//! the force path (`paper-fig7` in the heart motion, kb-dob) and the
//! console path (`console-contact` in Contact at 2 N: the mode machine and
//! the blended controller). One recorded beat of inputs is replayed
//! cyclically.
//!
//! `cargo bench -p beatforce-app --bench control_loop`

use std::hint::black_box;
use std::time::Duration;

use beatforce_app::{ControlLoop, DesiredForce, HeartFeed, TickInputs};
use beatforce_d2m2::{D2m2, Vector5};
use beatforce_heart::HeartSource;
use beatforce_ipc::{
    ConsoleCommand, ControllerMode, HeartTruth, JointState, ModeRequest, TipWrench,
};
use beatforce_sim::console::ConsoleInput;
use beatforce_sim::{Scenario, Simulation, console_timeline, tick_ns, tick_time_s};
use criterion::{Criterion, criterion_group, criterion_main};

/// One tick's messages.
type Messages = (JointState, TipWrench, HeartTruth, ConsoleCommand);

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

/// A loop of `name` run in closed loop up to `record_from_s`, then the
/// messages of the next 0.85 s (a beat) recorded; the loop is returned in
/// its state at the end, and the mode it was in.
fn recorded(name: &str, record_from_s: f64) -> (ControlLoop, Vec<Messages>, ControllerMode) {
    let mut sc = Scenario::bundled(name).unwrap().unwrap();
    if sc.heart.source.starts_with("recordings/") {
        sc.heart.source = format!("{}/../../{}", env!("CARGO_MANIFEST_DIR"), sc.heart.source);
    }
    let robot = D2m2::default_model().unwrap();
    let source = HeartSource::load(&sc.heart.source, sc.seed).unwrap();
    let sim = Simulation::new(&sc, &robot).unwrap();
    let mut world = sim.world(source.truth());
    let mut cl =
        ControlLoop::new(&sc, &robot, HeartFeed::Truth, DesiredForce::Console, 0.25).unwrap();
    let mut script = console_timeline(&sc, &robot).unwrap();
    let mut messages = Vec::new();
    let mut mode = ControllerMode::Idle;
    let end = ((record_from_s + 0.85) / sc.control_period_s) as usize;
    for n in 0..end {
        let s = world.sense();
        let (ns, t) = (tick_ns(&sc, n), tick_time_s(&sc, n));
        let js = JointState::new(ns, n as u64, s.q_rad.into(), s.qd_rad_s.into());
        let cf = TipWrench::new(ns, n as u64, s.measured_n.into());
        let truth = HeartTruth::new(
            ns,
            s.heart.position_m.into(),
            s.heart.velocity_m_s.into(),
            s.heart.acceleration_m_s2.into(),
        );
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
            None => ConsoleCommand::new(ns, [0.0; 3], s.desired_n, ModeRequest::Force, true, false),
        };
        console.stamp.seq = n as u64 + 1;
        let out = cl.step(&TickInputs {
            js: &js,
            cf: &cf,
            truth: Some(&truth),
            estimate: None,
            console: Some(&console),
        });
        mode = out.state.mode().unwrap();
        world.apply(&Vector5::from(out.command.tau_nm)).unwrap();
        if t >= record_from_s {
            messages.push((js, cf, truth, console));
        }
    }
    (cl, messages, mode)
}

fn bench_loop(c: &mut Criterion, label: &str, name: &str, from_s: f64, want: ControllerMode) {
    let (mut cl, messages, mode) = recorded(name, from_s);
    assert_eq!(mode, want, "{name} at {from_s} s");
    let mut i = 0;
    c.bench_function(label, |b| {
        b.iter(|| {
            let (js, cf, truth, console) = &messages[i];
            i = (i + 1) % messages.len();
            black_box(cl.step(black_box(&TickInputs {
                js,
                cf,
                truth: Some(truth),
                estimate: None,
                console: Some(console),
            })))
        })
    });
}

fn control_loop(c: &mut Criterion) {
    bench_loop(
        c,
        "ControlLoop::step (force path, paper-fig7, kb-dob)",
        "paper-fig7",
        4.0,
        ControllerMode::Force,
    );
    bench_loop(
        c,
        "ControlLoop::step (console path, console-contact, contact)",
        "console-contact",
        6.0,
        ControllerMode::Contact,
    );
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .sample_size(30)
        .warm_up_time(Duration::from_millis(300))
        .measurement_time(Duration::from_secs(1));
    targets = control_loop
}
criterion_main!(benches);
