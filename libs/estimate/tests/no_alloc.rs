//! The per-step methods never allocate: `update` and `estimate` of every
//! registered estimator run at the control rate through warm-up,
//! initialisation, tracking, outliers, invalid samples and a tracking stop
//! while a counting global allocator watches this thread.

use std::hint::black_box;

use beatforce_estimate::{
    ESTIMATOR_NAMES, EstimatorConfig, FourierEkf, HeartEstimator, TrackingSample, estimator_by_name,
};
use nalgebra::Vector3;

use beatforce_testkit::{CountingAllocator, measured};

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

/// 25 frames/s, 50 ms late, of a 1.4 Hz three-harmonic beat plus a slow
/// drift, with deterministic noise, an outlier every 41 frames, a NaN and
/// an out-of-order frame, and a one-second stop of the tracker at 9 s.
fn samples() -> Vec<TrackingSample> {
    let mut seed: u64 = 0x2545_F491_4F6C_DD1D;
    let mut noise = move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        ((seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 0.6e-3
    };
    let mut out = Vec::new();
    for i in 0..300 {
        let t = i as f64 * 0.04;
        if (9.0..10.0).contains(&t) {
            continue;
        }
        let th = std::f64::consts::TAU * 1.4 * t;
        let mut p = Vector3::new(
            2e-3 * th.cos() + 0.7e-3 * (2.0 * th + 0.5).cos() + 0.3e-3 * (3.0 * th).cos(),
            1e-3 * (th + 1.0).cos() + 1e-3 * (0.3 * t).sin(),
            2e-3 * (th + 2.0).cos() + 0.5e-3 * (2.0 * th - 1.0).cos(),
        ) + Vector3::new(noise(), noise(), noise());
        if i % 41 == 40 {
            p.x += 5e-3;
        }
        if i == 150 {
            p.y = f64::NAN;
        }
        out.push(TrackingSample {
            capture_time_s: t,
            arrival_time_s: t + 0.05,
            position_m: p,
        });
        if i == 200 {
            // A duplicate of an older frame, delivered late.
            out.push(TrackingSample {
                arrival_time_s: t + 0.06,
                ..out[out.len() - 5]
            });
        }
    }
    out
}

/// Steps `estimator` at 0.7 ms over `samples` (both per-step methods at
/// every tick they are due) and returns a checksum of the estimates.
fn run<E: HeartEstimator>(estimator: &E, state: &mut E::State, samples: &[TrackingSample]) -> f64 {
    let mut next = 0;
    let mut checksum = 0.0;
    let mut converged = 0u32;
    for n in 0..20_000u32 {
        let now = f64::from(n) * 0.7e-3;
        while next < samples.len() && samples[next].arrival_time_s <= now {
            black_box(estimator.update(state, &samples[next]));
            next += 1;
        }
        let e = estimator.estimate(state, now);
        checksum +=
            e.motion.position_m.x + e.position_std_m.y.min(1.0) + e.measurement_age_s.min(1.0);
        converged += u32::from(e.converged);
    }
    black_box(converged);
    checksum
}

#[test]
fn per_step_methods_never_allocate() {
    let samples = samples();
    let config = EstimatorConfig::default();
    for name in ESTIMATOR_NAMES {
        let estimator = estimator_by_name(name, &config).unwrap();
        let mut state = estimator.initial_state();
        let mut checksum = 0.0;
        let ((), ops) = measured(|| {
            checksum = run(&estimator, &mut state, &samples);
        });
        assert!(checksum.is_finite(), "{name}");
        assert_eq!(ops, 0, "{name}: {ops} heap operations while stepping");
        assert!(estimator.status(&state).accepted > 200, "{name}");
    }
    // The concrete type as well, and the initialisation really happened.
    let estimator = FourierEkf::new(&config).unwrap();
    let mut state = estimator.initial_state();
    let ((), ops) = measured(|| {
        black_box(run(&estimator, &mut state, &samples));
    });
    assert_eq!(ops, 0);
    assert!(state.is_initialised());
    assert!(estimator.status(&state).rejected_outliers > 0);
    assert!(estimator.status(&state).rejected_invalid >= 2);
}

#[test]
fn the_counter_sees_allocations() {
    let ((), ops) = measured(|| {
        black_box(vec![1u8; 64]);
    });
    assert!(ops >= 1, "the counting allocator must see a Vec");
}
