//! The control step allocates nothing: a counting global allocator sees no
//! allocation on this thread across thousands of controller steps, for
//! every law.

use beatforce_control::{
    AxisLaw, ControllerConfig, ControllerInput, ForceController, GuardSettings, HeartInput,
    LawKind, LawSettings,
};
use beatforce_d2m2::{D2m2, PostureGains, Vector3};
use beatforce_tissue::KelvinBoltzmannParams;

use beatforce_testkit::{CountingAllocator, measured};

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

#[test]
fn controller_step_allocates_nothing_for_any_law() {
    let robot = D2m2::default_model().unwrap();
    for kind in LawKind::ALL {
        let law = AxisLaw::new(
            kind,
            LawSettings::new(KelvinBoltzmannParams::PAPER_MISMATCHED_MODEL),
            0.7e-3,
        )
        .unwrap();
        let config = ControllerConfig {
            laws: [law; 3],
            into_tissue: [1.0, 1.0, -1.0],
            guard: GuardSettings::default(),
            posture: PostureGains::default(),
            compensate_friction: true,
        };
        let ctrl = ForceController::new(robot.clone(), config).unwrap();
        let mut state = ctrl.initial_state();
        let q = robot.home_rad();
        let origin = robot.tip_position(&q);
        let mut sum = 0.0;
        let ((), n) = measured(|| {
            for i in 0..5000 {
                let t = i as f64 * 0.7e-3;
                let input = ControllerInput {
                    q_rad: q,
                    qd_rad_s: q * 0.01 * t.sin(),
                    // Large forces past 2 s trip the guard: its path is measured too.
                    tip_force_n: Vector3::new(-1.0, -2.0, if t > 2.0 { 15.0 } else { 4.0 }),
                    heart: HeartInput {
                        displacement_m: Vector3::repeat(1e-3 * t.sin()),
                        ..HeartInput::default()
                    },
                    contact_origin_m: origin,
                    force_desired_n: Vector3::repeat(4.0),
                };
                sum += ctrl.step(&mut state, &input).tau_nm[0];
            }
        });
        assert_eq!(n, 0, "{}: {n} allocations", kind.name());
        assert!(sum.is_finite());
        assert!(
            state.guard.tripped,
            "{}: the guard path was exercised",
            kind.name()
        );
    }
}

#[test]
fn hybrid_step_allocates_nothing_through_every_mode() {
    use beatforce_control::{
        HybridConfig, HybridController, HybridInput, Mode, ModeConfig, ModeRequest, PositionGains,
    };
    let robot = D2m2::default_model().unwrap();
    let law = AxisLaw::new(
        LawKind::KbDob,
        LawSettings::new(KelvinBoltzmannParams::PAPER_MISMATCHED_MODEL),
        0.7e-3,
    )
    .unwrap();
    let config = HybridConfig {
        force: ControllerConfig {
            laws: [law; 3],
            into_tissue: [1.0, 1.0, -1.0],
            guard: GuardSettings::default(),
            posture: PostureGains::default(),
            compensate_friction: true,
        },
        modes: ModeConfig::default(),
        position: PositionGains::default(),
    };
    let ctrl = HybridController::new(robot.clone(), config).unwrap();
    let mut state = ctrl.initial_state();
    let q = robot.home_rad();
    let origin = robot.tip_position(&q);
    let mut seen = [false; 4];
    let ((), n) = measured(|| {
        for i in 0..8000 {
            let t = i as f64 * 0.7e-3;
            // Free, Approach, Contact (force on z pushes the tool up:
            // +z on the tip), Retract, then the guard's Fault.
            let (request, fz) = match t {
                t if t < 0.5 => (ModeRequest::Position, 0.0),
                t if t < 1.0 => (ModeRequest::Force, 0.0),
                t if t < 2.5 => (ModeRequest::Force, 2.0),
                t if t < 4.0 => (ModeRequest::Position, 0.0),
                _ => (ModeRequest::NoChange, 15.0),
            };
            let out = ctrl.step(
                &mut state,
                &HybridInput {
                    q_rad: q,
                    qd_rad_s: q * 0.01 * t.sin(),
                    tip_force_n: Vector3::new(0.0, 0.0, fz),
                    heart: HeartInput {
                        displacement_m: Vector3::repeat(1e-3 * t.sin()),
                        ..HeartInput::default()
                    },
                    request,
                    deadman: true,
                    clutch: false,
                    tip_setpoint_m: origin,
                    desired_force_n: 2.0,
                    console_stale: false,
                    input_stale: false,
                    heart_lost: false,
                },
            );
            let k = match out.modes.mode {
                Mode::Approach => 0,
                Mode::Contact => 1,
                Mode::Retract => 2,
                Mode::Fault => 3,
                _ => continue,
            };
            seen[k] = true;
        }
    });
    assert_eq!(n, 0, "{n} allocations");
    assert_eq!(seen, [true; 4], "approach, contact, retract, fault");
}
