//! One controller step, one plant period, and the whole 15 s three-axis
//! paper-fig7 scenario, on the full joint-space plant and on the reduced
//! plant the sweeps run (`beatforce_sim::reduced`; the heart table built
//! inside the measured run, as a single run would).

use beatforce_control::{
    AxisLaw, ControllerConfig, ControllerInput, ForceController, GuardSettings, HeartInput,
    LawKind, LawSettings,
};
use beatforce_d2m2::{D2m2, PostureGains, Vector3};
use beatforce_heart::{SyntheticConfig, SyntheticHeart};
use beatforce_sim::reduced::{ReducedSimulation, ScenarioTable, SweepRunOptions, TipInertiaMap};
use beatforce_sim::{RunOptions, Scenario, Simulation};
use beatforce_tissue::KelvinBoltzmannParams;
use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;

fn controller_step(c: &mut Criterion) {
    let robot = D2m2::default_model().unwrap();
    for kind in [LawKind::KbDob, LawKind::Paper] {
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
        let input = ControllerInput {
            q_rad: q,
            qd_rad_s: q * 0.01,
            tip_force_n: Vector3::new(-1.0, -2.0, 4.0),
            heart: HeartInput::default(),
            contact_origin_m: robot.tip_position(&q),
            force_desired_n: Vector3::new(4.0, 4.0, 4.0),
        };
        c.bench_function(&format!("controller step ({})", kind.name()), |b| {
            b.iter(|| black_box(ctrl.step(&mut state, black_box(&input))))
        });
    }
}

fn whole_scenario(c: &mut Criterion) {
    let robot = D2m2::default_model().unwrap();
    let scenario = Scenario::bundled("paper-fig7").unwrap().unwrap();
    let heart = SyntheticHeart::new(SyntheticConfig::default()).unwrap();
    let sim = Simulation::new(&scenario, &robot).unwrap();
    let mut group = c.benchmark_group("scenario");
    group.sample_size(10);
    group.bench_function("paper-fig7 15 s, 3 axes (kb-dob)", |b| {
        b.iter(|| black_box(sim.run(Some(&heart), &RunOptions { trace_every: 0 })))
    });
    let map = std::sync::Arc::new(TipInertiaMap::for_scenario(&scenario, &robot).unwrap());
    let reduced = ReducedSimulation::new(&scenario, &robot, map).unwrap();
    let opts = SweepRunOptions {
        trace_every: 0,
        heart_delay_ticks: 0,
    };
    group.bench_function("paper-fig7 15 s, 3 axes (kb-dob), reduced plant", |b| {
        b.iter(|| {
            let table = ScenarioTable::new(&scenario, Some(&heart), reduced.steps_per_tick());
            black_box(reduced.run(&table, &opts).unwrap())
        })
    });
    let table = ScenarioTable::new(&scenario, Some(&heart), reduced.steps_per_tick());
    group.bench_function(
        "paper-fig7 15 s, 3 axes (kb-dob), reduced plant, heart table shared",
        |b| b.iter(|| black_box(reduced.run(&table, &opts).unwrap())),
    );
    group.finish();
}

criterion_group!(benches, controller_step, whole_scenario);
criterion_main!(benches);
