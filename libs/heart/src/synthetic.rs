//! A synthetic beating heart: analytic motion of one heart-surface point
//! with exact derivatives.
//!
//! `x(t) = center + Σₕ Aₕ ∘ sin(h·φ(t) + ψₕ) + Σᵣ Rᵣ ∘ sin(2π·r·f_r·t + χᵣ)`
//!
//! per axis (∘: per-axis product): harmonics `h = 1, 2, …` of the heartbeat
//! phase φ and harmonics `r` of respiration at the constant rate `f_r`.
//!
//! ## Heart-rate variability
//! Beat `k` lasts `T_k`, drawn independently from a normal distribution of
//! mean `60/bpm` s and standard deviation `hrv·60/bpm`, truncated to ±3σ
//! and to ±25 % (seeded ChaCha8; a sequence of `beat_cycle` beats, repeated
//! cyclically so that the motion is defined at every time). The phase gains
//! exactly 2π over each beat. Its instantaneous frequency `f = φ'/2π` is, on
//! beat `k` at `u = (t − τ_k)/T_k`,
//!
//! `f = b_k + (b_{k+1} − b_k)·(3u² − 2u³) + c_k·30u²(1 − u)²`,
//!
//! with `b_k = (1/T_{k−1} + 1/T_k)/2` at the beat boundaries and
//! `c_k = 1/T_k − (b_k + b_{k+1})/2` making the beat last `T_k`: f is C¹, so
//! φ is C² and x, ẋ, ẍ are continuous, and f stays above 30 % of the mean
//! rate. With `hrv = 0` every beat lasts `60/bpm` and f is constant.

use crate::error::{ParamError, in_range};
use crate::motion::{HeartMotion, HeartSample};
use nalgebra::Vector3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use std::f64::consts::TAU;

/// One harmonic of a periodic motion: per-axis amplitude (m) and phase
/// (rad).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Harmonic {
    /// Amplitude on each axis, m (half the peak-to-peak of this harmonic).
    pub amplitude_m: Vector3<f64>,
    /// Phase on each axis, rad.
    pub phase_rad: Vector3<f64>,
}

impl Harmonic {
    /// A harmonic from amplitudes in millimetres and phases in radians.
    pub fn mm(amplitude_mm: [f64; 3], phase_rad: [f64; 3]) -> Self {
        Self {
            amplitude_m: Vector3::from(amplitude_mm) * 1e-3,
            phase_rad: Vector3::from(phase_rad),
        }
    }
}

/// Parameters of [`SyntheticHeart`]. The default is a 72 bpm heart with
/// 4 % beat-to-beat variability and 15 breaths/min, amplitudes of the order
/// of the in vivo recording and the literature (docs/HEART.md).
#[derive(Clone, Debug, PartialEq)]
pub struct SyntheticConfig {
    /// Mean heart rate, beats/min, in [30, 240].
    pub heart_rate_bpm: f64,
    /// Standard deviation of the beat period as a fraction of the mean
    /// period, in [0, 0.1] (0: a perfectly regular heart).
    pub hrv: f64,
    /// Heartbeat harmonics, fundamental first (at most 16).
    pub heart: Vec<Harmonic>,
    /// Respiration rate, breaths/min, in [0, 60] (0: no respiration).
    pub respiration_per_min: f64,
    /// Respiration harmonics, fundamental first (at most 16).
    pub respiration: Vec<Harmonic>,
    /// Mean position, m.
    pub center_m: Vector3<f64>,
    /// Beats drawn before the sequence of periods repeats, in [1, 100 000].
    pub beat_cycle: usize,
    /// Seed of the beat periods.
    pub seed: u64,
}

impl SyntheticConfig {
    /// Default mean heart rate, beats/min.
    pub const DEFAULT_BPM: f64 = 72.0;
    /// Default beat-period variability (fraction of the mean period).
    pub const DEFAULT_HRV: f64 = 0.04;
    /// Default respiration rate, breaths/min.
    pub const DEFAULT_RESPIRATION_PER_MIN: f64 = 15.0;

    /// The default heartbeat harmonics: amplitudes (mm) and phases (rad)
    /// per axis. Relative sizes and phases follow a least-squares fit of the
    /// in vivo recording's harmonics; amplitudes give a few mm peak-to-peak.
    pub fn default_heart() -> Vec<Harmonic> {
        vec![
            Harmonic::mm([1.00, 0.55, 0.75], [-1.5, 2.1, 1.6]),
            Harmonic::mm([0.80, 0.30, 0.70], [-0.5, -1.4, -1.2]),
            Harmonic::mm([0.45, 0.15, 0.50], [-1.8, 0.4, -0.65]),
            Harmonic::mm([0.20, 0.08, 0.25], [1.5, -1.2, 1.0]),
        ]
    }

    /// The default respiration harmonics (mm, rad).
    pub fn default_respiration() -> Vec<Harmonic> {
        vec![
            Harmonic::mm([1.00, 0.30, 0.60], [0.0, 0.5, 2.5]),
            Harmonic::mm([0.20, 0.06, 0.12], [1.0, -0.3, 0.8]),
        ]
    }

    /// Scales every respiration amplitude by `factor` (0 removes it).
    pub fn with_respiration_scale(mut self, factor: f64) -> Self {
        for h in &mut self.respiration {
            h.amplitude_m *= factor;
        }
        self
    }
}

impl Default for SyntheticConfig {
    fn default() -> Self {
        Self {
            heart_rate_bpm: Self::DEFAULT_BPM,
            hrv: Self::DEFAULT_HRV,
            heart: Self::default_heart(),
            respiration_per_min: Self::DEFAULT_RESPIRATION_PER_MIN,
            respiration: Self::default_respiration(),
            center_m: Vector3::zeros(),
            beat_cycle: 512,
            seed: 1,
        }
    }
}

/// Per-beat data of the phase law.
#[derive(Clone, Copy, Debug)]
struct Beat {
    start_s: f64,
    period_s: f64,
    /// Frequency at the beat's start and end, beats/s.
    f_start: f64,
    f_end: f64,
    /// The bump that makes the beat last `period_s`, beats/s.
    bump: f64,
}

/// The analytic heart (module docs). Immutable; `sample` is O(log beats)
/// and does not allocate.
#[derive(Clone, Debug)]
pub struct SyntheticHeart {
    config: SyntheticConfig,
    beats: Vec<Beat>,
    cycle_s: f64,
    /// Per heartbeat harmonic and axis: amplitude, cos and sin of the phase.
    heart_terms: Vec<[Term; 3]>,
    /// The same for the respiration harmonics.
    respiration_terms: Vec<[Term; 3]>,
}

/// One harmonic on one axis, `a·sin(n·φ + ψ)` as `a·(cos ψ, sin ψ)`.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Term {
    a_cos: f64,
    a_sin: f64,
}

fn terms(harmonics: &[Harmonic]) -> Vec<[Term; 3]> {
    harmonics
        .iter()
        .map(|h| {
            std::array::from_fn(|axis| {
                let (s, c) = h.phase_rad[axis].sin_cos();
                let a = h.amplitude_m[axis];
                Term {
                    a_cos: a * c,
                    a_sin: a * s,
                }
            })
        })
        .collect()
}

fn check_harmonics(name: &'static str, h: &[Harmonic]) -> Result<(), ParamError> {
    in_range(name, h.len() as f64, 0.0, 16.0, "[0, 16] harmonics")?;
    for x in h {
        for a in x.amplitude_m.iter() {
            in_range(name, *a, 0.0, 1.0, "amplitudes in [0, 1] m")?;
        }
        for p in x.phase_rad.iter() {
            in_range(name, *p, -1e3, 1e3, "phases in [-1000, 1000] rad")?;
        }
    }
    Ok(())
}

impl SyntheticHeart {
    /// Validates the configuration and draws the beat periods.
    pub fn new(config: SyntheticConfig) -> Result<Self, ParamError> {
        in_range("bpm", config.heart_rate_bpm, 30.0, 240.0, "[30, 240]")?;
        in_range("hrv", config.hrv, 0.0, 0.1, "[0, 0.1]")?;
        in_range(
            "respiration_per_min",
            config.respiration_per_min,
            0.0,
            60.0,
            "[0, 60]",
        )?;
        in_range(
            "beat_cycle",
            config.beat_cycle as f64,
            1.0,
            1e5,
            "[1, 100000]",
        )?;
        check_harmonics("heart", &config.heart)?;
        check_harmonics("respiration", &config.respiration)?;
        for c in config.center_m.iter() {
            in_range("center_m", *c, -1e3, 1e3, "[-1000, 1000] m")?;
        }

        let mean_s = 60.0 / config.heart_rate_bpm;
        let sigma_s = config.hrv * mean_s;
        let limit_s = (3.0 * sigma_s).min(0.25 * mean_s);
        let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
        let normal = Normal::new(0.0, sigma_s).map_err(|_| ParamError::OutOfRange {
            name: "hrv",
            value: config.hrv,
            range: "[0, 0.1]",
        })?;
        let periods: Vec<f64> = (0..config.beat_cycle)
            .map(|_| {
                if sigma_s > 0.0 {
                    mean_s + normal.sample(&mut rng).clamp(-limit_s, limit_s)
                } else {
                    mean_s
                }
            })
            .collect();
        let m = periods.len();
        let boundary = |k: usize| 0.5 * (1.0 / periods[(k + m - 1) % m] + 1.0 / periods[k % m]);
        let mut beats = Vec::with_capacity(m);
        let mut start_s = 0.0;
        for (k, &period_s) in periods.iter().enumerate() {
            let (f_start, f_end) = (boundary(k), boundary(k + 1));
            beats.push(Beat {
                start_s,
                period_s,
                f_start,
                f_end,
                bump: 1.0 / period_s - 0.5 * (f_start + f_end),
            });
            start_s += period_s;
        }
        Ok(Self {
            heart_terms: terms(&config.heart),
            respiration_terms: terms(&config.respiration),
            config,
            beats,
            cycle_s: start_s,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &SyntheticConfig {
        &self.config
    }

    /// The drawn beat periods, s (one cycle; they repeat).
    pub fn beat_periods_s(&self) -> impl ExactSizeIterator<Item = f64> + '_ {
        self.beats.iter().map(|b| b.period_s)
    }

    /// Heartbeat phase at `t_s` in beats within the current cycle of
    /// periods (so in [0, beat_cycle)), its rate (beats/s) and the rate's
    /// derivative (beats/s²).
    pub fn heart_phase(&self, t_s: f64) -> (f64, f64, f64) {
        let tau = t_s - self.cycle_s * (t_s / self.cycle_s).floor();
        // The last beat starting at or before tau.
        let k = self
            .beats
            .partition_point(|b| b.start_s <= tau)
            .saturating_sub(1);
        let b = &self.beats[k];
        let u = ((tau - b.start_s) / b.period_s).clamp(0.0, 1.0);
        let (u2, u3) = (u * u, u * u * u);
        let df = b.f_end - b.f_start;
        let beats = k as f64
            + b.period_s
                * (b.f_start * u
                    + df * (u3 - 0.5 * u2 * u2)
                    + b.bump * (10.0 * u3 - 15.0 * u2 * u2 + 6.0 * u2 * u3));
        let rate = b.f_start + df * (3.0 * u2 - 2.0 * u3) + b.bump * 30.0 * u2 * (1.0 - u).powi(2);
        let rate_dot = (df * (6.0 * u - 6.0 * u2) + b.bump * (60.0 * u - 180.0 * u2 + 120.0 * u3))
            / b.period_s;
        (beats, rate, rate_dot)
    }
}

/// Adds `Σ A ∘ sin(n·φ + ψ)` and its derivatives for phase φ (rad), φ'
/// (rad/s), φ'' (rad/s²). `sin(n·φ + ψ) = sin(nφ)·cos ψ + cos(nφ)·sin ψ`,
/// with `sin(nφ)`, `cos(nφ)` from one `sin_cos` by the angle-addition
/// recurrence (at most 16 harmonics: a few ulps).
fn add_harmonics(out: &mut HeartSample, terms: &[[Term; 3]], phi: f64, dphi: f64, ddphi: f64) {
    let (s1, c1) = phi.sin_cos();
    let (mut sn, mut cn) = (s1, c1);
    for (i, per_axis) in terms.iter().enumerate() {
        let n = (i + 1) as f64;
        for (axis, t) in per_axis.iter().enumerate() {
            let s = sn * t.a_cos + cn * t.a_sin; // a·sin(nφ + ψ)
            let c = cn * t.a_cos - sn * t.a_sin; // a·cos(nφ + ψ)
            out.position_m[axis] += s;
            out.velocity_m_s[axis] += n * dphi * c;
            out.acceleration_m_s2[axis] += n * ddphi * c - n * n * dphi * dphi * s;
        }
        (sn, cn) = (sn * c1 + cn * s1, cn * c1 - sn * s1);
    }
}

impl HeartMotion for SyntheticHeart {
    fn sample(&self, t_s: f64) -> HeartSample {
        let mut out = HeartSample {
            position_m: self.config.center_m,
            ..HeartSample::default()
        };
        let (beats, rate, rate_dot) = self.heart_phase(t_s);
        add_harmonics(
            &mut out,
            &self.heart_terms,
            TAU * beats.fract(),
            TAU * rate,
            TAU * rate_dot,
        );
        let f_r = self.config.respiration_per_min / 60.0;
        let cycles = f_r * t_s;
        add_harmonics(
            &mut out,
            &self.respiration_terms,
            TAU * (cycles - cycles.floor()),
            TAU * f_r,
            0.0,
        );
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::motion::tests::assert_derivatives_match;

    #[test]
    fn is_deterministic_per_seed() {
        let a = SyntheticHeart::new(SyntheticConfig::default()).unwrap();
        let b = SyntheticHeart::new(SyntheticConfig::default()).unwrap();
        let c = SyntheticHeart::new(SyntheticConfig {
            seed: 2,
            ..SyntheticConfig::default()
        })
        .unwrap();
        let mut differs = false;
        for i in 0..2000 {
            let t = i as f64 * 0.037 - 10.0;
            assert_eq!(a.sample(t), b.sample(t));
            differs |= (a.sample(t).position_m - c.sample(t).position_m).norm() > 1e-6;
        }
        assert!(differs, "another seed gives another heart");
    }

    #[test]
    fn derivatives_match_finite_differences() {
        let h = SyntheticHeart::new(SyntheticConfig {
            hrv: 0.1,
            ..SyntheticConfig::default()
        })
        .unwrap();
        // Everywhere, including across beat boundaries and the cycle's wrap.
        let cycle = h.cycle_s;
        let mut times: Vec<f64> = (0..3000).map(|i| -5.0 + i as f64 * 0.0131).collect();
        times.extend(h.beats.iter().take(20).map(|b| b.start_s));
        times.extend([cycle, -cycle, 3.0 * cycle]);
        assert_derivatives_match(&h, &times, 1e-5);
    }

    #[test]
    fn phase_is_continuous_and_monotonic_with_the_drawn_periods() {
        let h = SyntheticHeart::new(SyntheticConfig {
            hrv: 0.1,
            beat_cycle: 64,
            ..SyntheticConfig::default()
        })
        .unwrap();
        let mut last = h.heart_phase(0.0).0;
        let mut wraps = 0;
        let mut t = 0.0;
        while t < 2.5 * h.cycle_s {
            t += 1e-3;
            let (p, rate, _) = h.heart_phase(t);
            assert!(rate > 0.3 * 1.2, "rate {rate} at {t}");
            let step = if p < last { p + 64.0 - last } else { p - last };
            if p < last {
                wraps += 1;
            }
            assert!(step > 0.0 && step < 3e-3, "phase step {step} at {t}");
            last = p;
        }
        assert_eq!(wraps, 2);
        // Each beat lasts its drawn period: the phase is an integer at the
        // beat starts.
        for b in &h.beats {
            let (p, _, _) = h.heart_phase(b.start_s + 1e-12);
            assert!((p - p.round()).abs() < 1e-6, "{p}");
        }
    }

    #[test]
    fn hrv_changes_beat_periods() {
        let regular = SyntheticHeart::new(SyntheticConfig {
            hrv: 0.0,
            ..SyntheticConfig::default()
        })
        .unwrap();
        assert!(
            regular
                .beat_periods_s()
                .all(|p| (p - 60.0 / 72.0).abs() < 1e-15)
        );
        let varied = SyntheticHeart::new(SyntheticConfig {
            hrv: 0.05,
            ..SyntheticConfig::default()
        })
        .unwrap();
        let p: Vec<f64> = varied.beat_periods_s().collect();
        let mean = p.iter().sum::<f64>() / p.len() as f64;
        let sd = (p.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / p.len() as f64).sqrt();
        assert!((mean - 60.0 / 72.0).abs() < 0.01, "mean {mean}");
        assert!((sd / mean - 0.05).abs() < 0.01, "relative sd {}", sd / mean);
        // The motion's beats differ too: zero-crossings of the heart phase
        // come at the drawn times, not at the regular ones.
        let starts: Vec<f64> = varied.beats.iter().take(10).map(|b| b.start_s).collect();
        let regular_starts: Vec<f64> = (0..10).map(|k| k as f64 * 60.0 / 72.0).collect();
        assert!(
            starts
                .iter()
                .zip(&regular_starts)
                .any(|(a, b)| (a - b).abs() > 0.02)
        );
    }

    #[test]
    fn default_motion_is_of_the_in_vivo_order() {
        let h = SyntheticHeart::new(SyntheticConfig::default()).unwrap();
        let (mut lo, mut hi) = (Vector3::repeat(f64::MAX), Vector3::repeat(f64::MIN));
        let mut v_max: f64 = 0.0;
        for i in 0..60_000 {
            let s = h.sample(i as f64 * 1e-3);
            lo = lo.inf(&s.position_m);
            hi = hi.sup(&s.position_m);
            v_max = v_max.max(s.velocity_m_s.norm());
        }
        let pp = (hi - lo) * 1e3;
        for axis in 0..3 {
            assert!(pp[axis] > 1.5 && pp[axis] < 8.0, "pp {pp:?} mm");
        }
        assert!(v_max > 0.02 && v_max < 0.1, "peak speed {v_max} m/s");
    }

    #[test]
    fn rejects_out_of_range_parameters() {
        let bad = [
            SyntheticConfig {
                heart_rate_bpm: 0.0,
                ..SyntheticConfig::default()
            },
            SyntheticConfig {
                hrv: f64::NAN,
                ..SyntheticConfig::default()
            },
            SyntheticConfig {
                hrv: 0.5,
                ..SyntheticConfig::default()
            },
            SyntheticConfig {
                respiration_per_min: -1.0,
                ..SyntheticConfig::default()
            },
            SyntheticConfig {
                beat_cycle: 0,
                ..SyntheticConfig::default()
            },
            SyntheticConfig::default().with_respiration_scale(-1.0),
        ];
        for c in bad {
            assert!(SyntheticHeart::new(c).is_err());
        }
        let err = SyntheticHeart::new(SyntheticConfig {
            heart_rate_bpm: 500.0,
            ..SyntheticConfig::default()
        })
        .unwrap_err();
        assert_eq!(err.to_string(), "bpm = 500 is out of range [30, 240]");
    }
}
