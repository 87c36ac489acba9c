//! The plant's hot paths on `paper-fig7` in contact with the beating heart
//! (synthetic, from 3 s): one control period of the plant alone
//! (`Plant::advance`: 4 RK4 substeps of the D2M2's joint-space dynamics on
//! three Kelvin-Boltzmann axes, from recorded closed-loop states and
//! torques), the contact the sensor sees (`Plant::contact`), and one whole
//! simulator tick (`World::sense`, the kb-dob controller's step,
//! `World::apply`).
//!
//! `cargo bench -p beatforce-sim --bench plant_step`

use std::hint::black_box;
use std::time::Duration;

use beatforce_control::{ControllerInput, HeartInput};
use beatforce_d2m2::{D2m2, Vector3, Vector5};
use beatforce_heart::{HeartMotion, SyntheticConfig, SyntheticHeart};
use beatforce_sim::{
    PlantState, Scenario, Sensed, Simulation, World, build_controller, contact_origin_m,
};
use criterion::{Criterion, criterion_group, criterion_main};

/// The controller's input for a sensed tick (truth heart feed), as
/// `Simulation::run` builds it.
fn input(s: &Sensed, origin_m: Vector3<f64>) -> ControllerInput {
    ControllerInput {
        q_rad: s.q_rad,
        qd_rad_s: s.qd_rad_s,
        tip_force_n: s.measured_n,
        heart: HeartInput {
            displacement_m: s.heart.position_m,
            velocity_m_s: s.heart.velocity_m_s,
            acceleration_m_s2: s.heart.acceleration_m_s2,
        },
        contact_origin_m: origin_m,
        force_desired_n: Vector3::from(s.desired_n),
    }
}

fn plant_step(c: &mut Criterion) {
    let robot = D2m2::default_model().unwrap();
    let mut scenario = Scenario::bundled("paper-fig7").unwrap().unwrap();
    // Long enough for the benches below (a world may also be stepped past
    // its end); not much longer: `World::sense` scans the command's edges.
    scenario.duration_s = 120.0;
    let heart = SyntheticHeart::new(SyntheticConfig::default()).unwrap();
    let sim = Simulation::new(&scenario, &robot).unwrap();
    let controller = build_controller(&scenario, &robot).unwrap();
    let origin = contact_origin_m(&robot);
    let mut world: World<'_> = sim.world(Some(&heart as &dyn HeartMotion));
    let mut ctrl_state = controller.initial_state();

    // 4 s of closed loop (into the heart motion), then one beat recorded.
    let mut recorded: Vec<(PlantState, Vector5)> = Vec::new();
    for n in 0..(5.0 / scenario.control_period_s) as usize {
        let s = world.sense();
        let tau = controller.step(&mut ctrl_state, &input(&s, origin)).tau_nm;
        if n as f64 * scenario.control_period_s >= 4.0 {
            recorded.push((*world.plant_state(), tau));
        }
        world.apply(&tau).unwrap();
    }
    let plant = sim.plant();
    let profile = world.heart();

    let mut i = 0;
    c.bench_function("plant period (4 RK4 substeps, 3 tissue axes)", |b| {
        b.iter(|| {
            let (mut state, tau) = recorded[i];
            i = (i + 1) % recorded.len();
            plant.advance(&mut state, black_box(&tau), profile).unwrap();
            black_box(state)
        })
    });
    let mut i = 0;
    c.bench_function("plant contact (sensing)", |b| {
        b.iter(|| {
            let (state, _) = &recorded[i];
            i = (i + 1) % recorded.len();
            let h = profile.sample(state.t_s);
            black_box(plant.contact(black_box(&state.q_rad), &state.qd_rad_s, &h, &state.tissue))
        })
    });

    let mut world = sim.world(Some(&heart as &dyn HeartMotion));
    let mut ctrl_state = controller.initial_state();
    for _ in 0..(4.0 / scenario.control_period_s) as usize {
        let s = world.sense();
        let tau = controller.step(&mut ctrl_state, &input(&s, origin)).tau_nm;
        world.apply(&tau).unwrap();
    }
    c.bench_function("simulator tick (sense, kb-dob step, apply)", |b| {
        b.iter(|| {
            let s = world.sense();
            let tau = controller.step(&mut ctrl_state, &input(&s, origin)).tau_nm;
            world.apply(black_box(&tau)).unwrap();
        })
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .sample_size(30)
        .warm_up_time(Duration::from_millis(300))
        .measurement_time(Duration::from_secs(1));
    targets = plant_step
}
criterion_main!(benches);
