//! One control tick of every law: the per-axis law alone (`AxisLaw::step`),
//! the 3D force controller around it (`ForceController::step`: operational
//! space dynamics, feedback linearisation, guard, posture), and the
//! console path's blended controller (`HybridController::step`) in free
//! motion and in contact. Inputs vary from tick to tick over one heart beat.
//!
//! `cargo bench -p beatforce-control --bench controller_step`

use std::hint::black_box;
use std::time::Duration;

use beatforce_control::{
    AxisInput, AxisLaw, AxisState, ControllerConfig, ControllerInput, ForceController,
    GuardSettings, HeartInput, HybridConfig, HybridController, HybridInput, LawKind, LawSettings,
    Mode, ModeConfig, ModeRequest, PositionGains,
};
use beatforce_d2m2::{D2m2, PostureGains, Vector3};
use beatforce_tissue::KelvinBoltzmannParams;
use criterion::{Criterion, criterion_group, criterion_main};

const PERIOD_S: f64 = 0.7e-3;
/// Ticks of one 1.2 Hz beat.
const BEAT_TICKS: usize = 1190;

fn law(kind: LawKind) -> AxisLaw {
    AxisLaw::new(
        kind,
        LawSettings::new(KelvinBoltzmannParams::PAPER_MISMATCHED_MODEL),
        PERIOD_S,
    )
    .unwrap()
}

fn force_config(kind: LawKind) -> ControllerConfig {
    ControllerConfig {
        laws: [law(kind); 3],
        into_tissue: [1.0, 1.0, -1.0],
        guard: GuardSettings::default(),
        posture: PostureGains::default(),
        compensate_friction: true,
    }
}

/// The heart's phase at tick `i` (rad).
fn phase(i: usize) -> f64 {
    std::f64::consts::TAU * (i % BEAT_TICKS) as f64 / BEAT_TICKS as f64
}

fn axis_law_step(c: &mut Criterion) {
    let inputs: Vec<AxisInput> = (0..BEAT_TICKS)
        .map(|i| {
            let th = phase(i);
            AxisInput {
                x_r_m: 2e-3,
                v_r_m_s: 1e-3 * th.cos(),
                x_h_m: 1e-3 * th.sin(),
                v_h_m_s: 7.5e-3 * th.cos(),
                a_h_m_s2: -0.057 * th.sin(),
                force_n: 4.0 + 0.5 * th.sin(),
                force_desired_n: 4.0,
            }
        })
        .collect();
    for kind in LawKind::ALL {
        let law = law(kind);
        let mut state = AxisState::default();
        let mut i = 0;
        c.bench_function(&format!("axis law step ({})", kind.name()), |b| {
            b.iter(|| {
                let input = &inputs[i];
                i = (i + 1) % inputs.len();
                black_box(law.step(&mut state, black_box(input)))
            })
        });
    }
}

fn force_controller_step(c: &mut Criterion) {
    let robot = D2m2::default_model().unwrap();
    let q0 = robot.home_rad();
    let origin = robot.tip_position(&q0);
    let inputs: Vec<ControllerInput> = (0..BEAT_TICKS)
        .map(|i| {
            let th = phase(i);
            ControllerInput {
                q_rad: q0 * (1.0 + 0.01 * th.sin()),
                qd_rad_s: q0 * 0.01 * th.cos(),
                tip_force_n: Vector3::new(-4.0, -4.0, 4.0) * (1.0 + 0.1 * th.sin()),
                heart: HeartInput {
                    displacement_m: Vector3::repeat(1e-3 * th.sin()),
                    velocity_m_s: Vector3::repeat(7.5e-3 * th.cos()),
                    acceleration_m_s2: Vector3::repeat(-0.057 * th.sin()),
                },
                contact_origin_m: origin,
                force_desired_n: Vector3::repeat(4.0),
            }
        })
        .collect();
    for kind in LawKind::ALL {
        let ctrl = ForceController::new(robot.clone(), force_config(kind)).unwrap();
        let mut state = ctrl.initial_state();
        let mut i = 0;
        c.bench_function(&format!("force controller step ({})", kind.name()), |b| {
            b.iter(|| {
                let input = &inputs[i];
                i = (i + 1) % inputs.len();
                black_box(ctrl.step(&mut state, black_box(input)))
            })
        });
    }
}

fn hybrid_step(c: &mut Criterion) {
    let robot = D2m2::default_model().unwrap();
    let ctrl = HybridController::new(
        robot.clone(),
        HybridConfig {
            force: force_config(LawKind::KbDob),
            modes: ModeConfig::default(),
            position: PositionGains::default(),
        },
    )
    .unwrap();
    let q = robot.home_rad();
    let setpoint = robot.tip_position(&q);
    let input = |request, fz: f64, i: usize| {
        let th = phase(i);
        HybridInput {
            q_rad: q,
            qd_rad_s: q * 0.01 * th.cos(),
            // A force on z pushes the tool up: +z on the tip.
            tip_force_n: Vector3::new(0.0, 0.0, fz),
            heart: HeartInput {
                displacement_m: Vector3::repeat(1e-3 * th.sin()),
                velocity_m_s: Vector3::repeat(7.5e-3 * th.cos()),
                ..HeartInput::default()
            },
            request,
            deadman: true,
            clutch: false,
            tip_setpoint_m: setpoint,
            desired_force_n: 2.0,
            console_stale: false,
            input_stale: false,
            heart_lost: false,
        }
    };

    // Free motion: position control of the tip.
    let mut state = ctrl.initial_state();
    let mut i = 0;
    c.bench_function("hybrid step (free)", |b| {
        b.iter(|| {
            i += 1;
            black_box(ctrl.step(&mut state, black_box(&input(ModeRequest::Position, 0.0, i))))
        })
    });

    // Contact: approach, then 2 N measured holds the machine in Contact.
    let mut state = ctrl.initial_state();
    let mut n = 0;
    while state.modes.mode != Mode::Contact {
        let (request, fz) = if n < 700 {
            (ModeRequest::Position, 0.0)
        } else if n < 1400 {
            (ModeRequest::Force, 0.0)
        } else {
            (ModeRequest::Force, 2.0)
        };
        ctrl.step(&mut state, &input(request, fz, n));
        n += 1;
        assert!(n < 20_000, "the machine reached Contact");
    }
    c.bench_function("hybrid step (contact, kb-dob)", |b| {
        b.iter(|| {
            n += 1;
            black_box(ctrl.step(&mut state, black_box(&input(ModeRequest::NoChange, 2.0, n))))
        })
    });
    assert_eq!(state.modes.mode, Mode::Contact, "benched in Contact");
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .sample_size(30)
        .warm_up_time(Duration::from_millis(300))
        .measurement_time(Duration::from_secs(1));
    targets = axis_law_step, force_controller_step, hybrid_step
}
criterion_main!(benches);
