//! One step (`force_n` then `advance`) of every tissue model at the D2M2's
//! 0.7 ms period, on a beating-heart indentation (6.5 mm peak, 1.2 Hz,
//! ramp inputs): the simulator's plant steps the Kelvin-Boltzmann model
//! per axis and substep; the fractional model's step is a sum over its
//! 8192-sample memory.
//!
//! `cargo bench -p beatforce-tissue --bench model_step`

use std::hint::black_box;
use std::time::Duration;

use beatforce_tissue::{
    Deformation, Fractional, FractionalParams, KelvinBoltzmann, KelvinBoltzmannParams, KelvinVoigt,
    KelvinVoigtParams, Maxwell, MaxwellBranch, MaxwellParams, TissueModel, Wiechert,
    WiechertParams,
};
use criterion::{Criterion, criterion_group, criterion_main};

const PERIOD_S: f64 = 0.7e-3;

/// One heart beat of 0.7 ms samples (the index wraps).
fn beat() -> Vec<Deformation> {
    let n = (1.0 / 1.2 / PERIOD_S).round() as usize;
    (0..n)
        .map(|i| {
            let w = std::f64::consts::TAU * 1.2;
            let t = i as f64 * PERIOD_S;
            Deformation::new(3.25e-3 * (1.0 - (w * t).cos()), 3.25e-3 * w * (w * t).sin())
        })
        .collect()
}

/// Benches `model`'s step from its relaxed state, the inputs cycling
/// through `inputs`.
fn bench_model<M: TissueModel>(c: &mut Criterion, name: &str, model: &M, inputs: &[Deformation]) {
    let mut state = model.relaxed_state(0.0);
    // A whole beat first: the state (and a fractional memory) is loaded.
    for u in inputs {
        model.step(&mut state, *u);
    }
    let mut i = 0;
    c.bench_function(&format!("tissue step ({name})"), |b| {
        b.iter(|| {
            let u = inputs[i];
            i = (i + 1) % inputs.len();
            black_box(model.step(&mut state, black_box(u)))
        })
    });
}

fn model_step(c: &mut Criterion) {
    let inputs = beat();
    let kb = KelvinBoltzmann::new(KelvinBoltzmannParams::PAPER_TISSUE, PERIOD_S).unwrap();
    bench_model(c, "kelvin-boltzmann", &kb, &inputs);
    let maxwell = Maxwell::new(
        MaxwellParams {
            k_n_per_m: 541.5,
            b_n_s_per_m: 30.7,
        },
        PERIOD_S,
    )
    .unwrap();
    bench_model(c, "maxwell", &maxwell, &inputs);
    let kv = KelvinVoigt::new(
        KelvinVoigtParams {
            k_n_per_m: 100.65,
            b_n_s_per_m: 5.0,
        },
        PERIOD_S,
    )
    .unwrap();
    bench_model(c, "kelvin-voigt", &kv, &inputs);
    let fractional = Fractional::new(
        FractionalParams {
            k: 200.0,
            order: FractionalParams::PAPER_ORDER,
            memory_len: FractionalParams::DEFAULT_MEMORY_LEN,
        },
        PERIOD_S,
    )
    .unwrap();
    bench_model(c, "fractional, 8192 samples", &fractional, &inputs);
    let wiechert = Wiechert::new(
        WiechertParams {
            k_inf_n_per_m: 100.0,
            branches: vec![
                MaxwellBranch {
                    k_n_per_m: 300.0,
                    tau_s: 0.05,
                },
                MaxwellBranch {
                    k_n_per_m: 150.0,
                    tau_s: 0.8,
                },
            ],
        },
        PERIOD_S,
    )
    .unwrap();
    bench_model(c, "wiechert, 2 branches", &wiechert, &inputs);
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .sample_size(30)
        .warm_up_time(Duration::from_millis(300))
        .measurement_time(Duration::from_secs(1));
    targets = model_step
}
criterion_main!(benches);
