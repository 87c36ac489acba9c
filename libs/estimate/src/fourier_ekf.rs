//! `fourier-ekf`: an extended Kalman filter on a Fourier series of the
//! heartbeat whose fundamental frequency is a state (after Yuen et al.,
//! "Robotic motion compensation for beating heart intracardiac surgery",
//! IJRR 2009: an EKF on the harmonics of a time-varying heart rate), plus a
//! slow drift for respiration.
//!
//! ## Model
//! The heart point is, per axis `a`,
//!
//! ```text
//! p_a(t) = c_a(t) + Σ_{k=1..H} u_{k,a}(t)
//! ```
//!
//! where `c_a` is a drift (respiration, baseline) with slope `s_a` driven by
//! white acceleration, and each harmonic is an oscillator `(u, v)` rotating
//! at `k·ω`: `u̇ = −kω·v`, `v̇ = kω·u` (its amplitude and phase are the
//! Fourier coefficient). The heart rate `ω` (rad/s) is one state shared by
//! the three axes and random-walks (heart-rate drift); the heart phase
//! jitters coherently (a phase shift δ moves harmonic `k` by `k·δ`, on every
//! axis at once: beat-to-beat variability); each oscillator's coefficients
//! random-walk (the beat's shape changes). The state vector is
//!
//! ```text
//! [ω, (c, s, u_1, v_1, …, u_H, v_H) for x, y, z]      N = 1 + 3·(2 + 2H)
//! ```
//!
//! The measurement `z = p + noise` is linear in the state; only the time
//! update is nonlinear (rotation by `kωΔt`), linearised as an EKF. The mean
//! is propagated in closed form — the phase advance `kωΔt` — and averaged
//! over the phase spread the horizon accumulates (uncertain heart rate and
//! phase walk, variance σ²): the conditional mean of a harmonic under a
//! Gaussian phase error is its rotation shrunk by `exp(−k²σ²/2)`. The same
//! closed form predicts across the latency to any `now_s`: no integration,
//! no lag, no allocation.
//!
//! ## Velocity
//! The reported velocity and acceleration are those of the heartbeat: the
//! analytic derivatives of the predicted harmonics, `Σ −kω·v_k` and
//! `Σ −(kω)²·u_k`, shrunk over the phase spread like the position (above).
//! The drift enters the position (`c + s·Δt`) but not the velocity: its
//! slope `s` is the filter's catch-all for whatever moves slower than the
//! heartbeat, and with the acceleration density the drift needs to follow
//! respiration its bandwidth reaches the heart rate, so most of the slope
//! estimate is heartbeat-band noise rather than respiration speed (about
//! 1 mm/s RMS in vivo). On the in vivo recording, adding the slope to the velocity makes
//! its RMS error 4 % larger (10.51 against 10.10 mm/s at 50 ms latency); on
//! the synthetic hearts it changes it by about 1 %, either way.
//!
//! ## Adaptive process noise
//! The configured densities are multiplied by one factor λ that the
//! innovations drive: a running mean of the normalised innovation squared
//! above its expectation widens the process noise, below narrows it
//! (multiplicatively, within `[noise_scale_min, noise_scale_max]`). A
//! strictly periodic heart settles at a small λ (a stiff, precise filter);
//! irregular real motion keeps λ near one.
//!
//! ## Numerics
//! Joseph-form covariance update, symmetrised after every step; `ω` clamped
//! into the configured physiological band; innovations gated by their
//! squared Mahalanobis distance with a bounded run of rejections (then the
//! covariance is inflated and the measurement taken: the motion changed);
//! a lock onto half the heart rate (only the even harmonics carry energy)
//! is corrected by doubling the rate and moving harmonic `2k` to `k`; a
//! filter whose innovations stay inconsistent for seconds restarts its
//! initialisation. Rejected measurements do not drive the adaptive factor.
//!
//! ## Initialisation and convergence
//! Until the heart rate is known the filter tracks the drift only (the
//! harmonics are frozen at zero). The first measurements are buffered (a
//! fixed array, no allocation); once they span at least `init_min_span_s`
//! and `init_min_periods` detected periods, the period is found by a
//! YIN-style difference function, refined by a least-squares scan of the
//! harmonic fit residual over ±7.5 % of it, and the whole state is started
//! from the batch least-squares fit of the buffer at that rate, with its
//! covariance. The filter is converged once it has run a heart period past
//! initialisation with consistent innovations (running mean NIS below 6)
//! and a 3D position standard deviation below `converged_position_std_m`;
//! it stops being converged when the running mean NIS exceeds 12 or the
//! standard deviation twice the limit.

use nalgebra::{Cholesky, Const, Matrix3, SMatrix, SVector, Vector3};

use crate::config::{ConfigError, EstimatorConfig, FourierEkfConfig};
use crate::estimator::{Estimate, HeartEstimator, Rejection, TrackStatus, UpdateOutcome};
use crate::init::{InitBuffer, MAX_HARMONICS, detect_period, fit_harmonics};
use crate::{HeartSample, TrackingSample};

/// Harmonics of the heart rate the default filter models.
pub const HEART_HARMONICS: usize = 4;

/// State dimension of the default filter: `1 + 3·(2 + 2·HEART_HARMONICS)`.
pub const FOURIER_EKF_STATE_DIM: usize = 1 + 3 * (DRIFT + 2 * HEART_HARMONICS);

/// The `fourier-ekf` estimator with the default number of harmonics.
pub type FourierEkf = FourierEkfN<HEART_HARMONICS, FOURIER_EKF_STATE_DIM>;

/// The state of [`FourierEkf`].
pub type FourierEkfState = FourierEkfStateN<HEART_HARMONICS, FOURIER_EKF_STATE_DIM>;

/// Drift states per axis: offset and slope.
const DRIFT: usize = 2;
/// Heart rate the drift-only warm-up assumes before one is detected, Hz.
const WARM_UP_HEART_RATE_HZ: f64 = 1.2;
/// The drift follows the heartbeat during warm-up: its acceleration density
/// is this many times the configured one.
const WARM_UP_DRIFT_FACTOR: f64 = 100.0;
/// Prior standard deviation of the drift's slope at the first measurement,
/// m/s.
const FIRST_SLOPE_STD_M_S: f64 = 0.05;
/// Ridge of the initial batch fit, relative to the measurement count.
const INIT_RIDGE: f64 = 1e-3;
/// The initial covariance is the batch fit's, times this (model error:
/// heart-rate error across the buffer, respiration curvature).
const INIT_COVARIANCE_INFLATION: f64 = 4.0;
/// Relative standard deviation of the initial heart rate.
const INIT_RATE_REL_STD: f64 = 0.03;
/// Relative steps of the least-squares scan around the detected rate.
const INIT_SCAN_STEP: f64 = 0.015;
/// Steps on either side of the detected rate.
const INIT_SCAN_HALF_WIDTH: i32 = 5;
/// Weight of the newest normalised innovation in the running mean that
/// decides convergence (about one second at 25 frames/s).
const NIS_WEIGHT: f64 = 1.0 / 25.0;
/// Converged needs the running mean NIS below this (3 for a consistent
/// filter) …
const NIS_CONVERGED: f64 = 6.0;
/// … and is lost above this.
const NIS_LOST: f64 = 12.0;
/// A filter whose running mean NIS stays above [`NIS_LOST`] this long
/// restarts its initialisation, s.
const RELOCK_AFTER_S: f64 = 4.0;
/// The rate is taken for half the heart rate when the odd harmonics carry
/// less than this share of the even harmonics' energy.
const SUBHARMONIC_RATIO: f64 = 0.02;
/// Prior standard deviation of the harmonics restarted by an octave
/// correction, m.
const OCTAVE_PRIOR_M: f64 = 1e-3;
/// Covariance inflation when a run of rejections is ended by force.
const REJECTION_INFLATION: f64 = 4.0;

/// An extended Kalman filter on `H` harmonics of a shared, time-varying heart
/// rate plus a drift, for a state of dimension `N = 1 + 3·(2 + 2H)`
/// (checked at compile time, `1 ≤ H ≤ 6`). Use the alias [`FourierEkf`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FourierEkfN<const H: usize, const N: usize> {
    config: FourierEkfConfig,
    stale_after_s: f64,
    noise_var_m2: f64,
    omega_min: f64,
    omega_max: f64,
    /// Continuous-time densities (variance per second), SI.
    q_omega: f64,
    q_phase: f64,
    q_harmonic: f64,
    q_drift: f64,
    /// `k^-p`: the share of harmonic k in the coefficient random walk.
    harmonic_weight: [f64; H],
}

/// Mean and covariance.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Belief<const N: usize> {
    x: SVector<f64, N>,
    p: SMatrix<f64, N, N>,
}

/// The state of a [`FourierEkfN`]: the filter's mean and covariance at the
/// newest capture time, the initialisation buffer, the adaptive noise
/// factor and the counters.
#[derive(Clone, Debug)]
pub struct FourierEkfStateN<const H: usize, const N: usize> {
    status: TrackStatus,
    belief: Belief<N>,
    /// The drift has been started from a first measurement.
    started: bool,
    /// The heart rate and the harmonics have been started.
    initialised: bool,
    buffer: InitBuffer,
    initialised_at_s: f64,
    /// Running mean of NIS (convergence).
    nis_mean: f64,
    /// Running mean of NIS/3 (adaptation).
    nis_fast: f64,
    /// Adaptive factor on the process-noise variances.
    noise_scale: f64,
    /// Capture time since which `nis_mean` has been above [`NIS_LOST`].
    lost_since_s: Option<f64>,
    consecutive_rejections: u32,
    converged: bool,
}

impl<const H: usize, const N: usize> FourierEkfStateN<H, N> {
    /// True once the heart rate has been detected and the Fourier
    /// coefficients started.
    pub fn is_initialised(&self) -> bool {
        self.initialised
    }

    /// The heart rate, Hz (the warm-up guess before initialisation).
    pub fn heart_rate_hz(&self) -> f64 {
        self.belief.x[0] / core::f64::consts::TAU
    }

    /// Running mean of the normalised innovation squared (3 when the filter
    /// is consistent).
    pub fn nis_mean(&self) -> f64 {
        self.nis_mean
    }

    /// The adaptive factor on the process-noise variances.
    pub fn noise_scale(&self) -> f64 {
        self.noise_scale
    }
}

/// Process-noise densities in force at one step.
struct Densities {
    omega: f64,
    phase: f64,
    harmonic: f64,
    drift: f64,
}

/// Index of axis `a`'s drift offset (its slope follows).
const fn base<const H: usize>(a: usize) -> usize {
    1 + a * (DRIFT + 2 * H)
}

/// Index of axis `a`'s harmonic `k` (1-based) cosine component `u` (its
/// `v` follows).
const fn harmonic<const H: usize>(a: usize, k: usize) -> usize {
    base::<H>(a) + DRIFT + 2 * (k - 1)
}

/// `(cos kα, sin kα)` for k = 1..=H by the angle-addition recurrence.
fn harmonic_cos_sin<const H: usize>(alpha: f64) -> [(f64, f64); H] {
    let (s1, c1) = alpha.sin_cos();
    let mut out = [(1.0, 0.0); H];
    let (mut ck, mut sk) = (c1, s1);
    for item in out.iter_mut() {
        *item = (ck, sk);
        let next_c = ck * c1 - sk * s1;
        sk = sk * c1 + ck * s1;
        ck = next_c;
    }
    out
}

impl<const H: usize, const N: usize> FourierEkfN<H, N> {
    const DIMENSIONS_AGREE: () = assert!(
        N == 1 + 3 * (DRIFT + 2 * H) && H >= 1 && H <= MAX_HARMONICS,
        "FourierEkfN<H, N> needs N = 1 + 3 * (2 + 2 * H) and 1 <= H <= 6"
    );

    /// Builds the filter from the shared settings and its section.
    pub fn new(config: &EstimatorConfig) -> Result<Self, ConfigError> {
        let () = Self::DIMENSIONS_AGREE;
        let shared = config.validated()?;
        let c = shared.fourier_ekf.validated()?;
        let tau = core::f64::consts::TAU;
        Ok(Self {
            config: c,
            stale_after_s: shared.stale_after_s(),
            noise_var_m2: shared.measurement_noise_m.powi(2),
            omega_min: tau * c.heart_rate_min_hz,
            omega_max: tau * c.heart_rate_max_hz,
            q_omega: (tau * c.heart_rate_walk_hz_per_sqrt_s).powi(2),
            q_phase: c.phase_walk_rad_per_sqrt_s.powi(2),
            q_harmonic: c.harmonic_walk_m_per_sqrt_s.powi(2),
            q_drift: c.drift_accel_m_s2_per_sqrt_hz.powi(2),
            harmonic_weight: core::array::from_fn(|i| {
                ((i + 1) as f64).powf(-c.harmonic_walk_exponent)
            }),
        })
    }

    /// The filter's own section of the configuration.
    pub fn config(&self) -> &FourierEkfConfig {
        &self.config
    }

    /// The state before any measurement: drift-only, heart rate unknown.
    pub fn initial_state(&self) -> FourierEkfStateN<H, N> {
        let mut x = SVector::<f64, N>::zeros();
        x[0] =
            (core::f64::consts::TAU * WARM_UP_HEART_RATE_HZ).clamp(self.omega_min, self.omega_max);
        FourierEkfStateN {
            status: TrackStatus::default(),
            belief: Belief {
                x,
                p: SMatrix::zeros(),
            },
            started: false,
            initialised: false,
            buffer: InitBuffer::new(),
            initialised_at_s: f64::NAN,
            nis_mean: 3.0,
            nis_fast: 1.0,
            noise_scale: 1.0,
            lost_since_s: None,
            consecutive_rejections: 0,
            converged: false,
        }
    }

    /// The process-noise densities in force: the configured ones times the
    /// adaptive factor; during warm-up only the (wide) drift.
    fn densities(&self, initialised: bool, noise_scale: f64) -> Densities {
        if initialised {
            Densities {
                omega: self.q_omega * noise_scale,
                phase: self.q_phase * noise_scale,
                harmonic: self.q_harmonic * noise_scale,
                drift: self.q_drift * noise_scale,
            }
        } else {
            Densities {
                omega: 0.0,
                phase: 0.0,
                harmonic: 0.0,
                drift: self.q_drift * WARM_UP_DRIFT_FACTOR,
            }
        }
    }

    /// `exp(−k²σ²/2)` for the phase variance σ² accumulated over `dt` from
    /// the heart-rate uncertainty `var_omega` and the phase walk.
    fn phase_shrink(var_omega: f64, q: &Densities, dt: f64) -> [f64; H] {
        let phase_var = var_omega * dt * dt + q.phase * dt + q.omega * dt * dt * dt / 3.0;
        core::array::from_fn(|i| {
            let k = (i + 1) as f64;
            (-0.5 * k * k * phase_var).exp()
        })
    }

    /// Propagates the belief by `dt` (≥ 0).
    fn predict(&self, b: &mut Belief<N>, q: &Densities, dt: f64) {
        let omega = b.x[0];
        let rot = harmonic_cos_sin::<H>(omega * dt);
        let shrink = Self::phase_shrink(b.p[(0, 0)], q, dt);
        let mut f = SMatrix::<f64, N, N>::identity();
        for a in 0..3 {
            let i0 = base::<H>(a);
            f[(i0, i0 + 1)] = dt;
            b.x[i0] += b.x[i0 + 1] * dt;
            for k in 1..=H {
                let i = harmonic::<H>(a, k);
                let (ck, sk) = rot[k - 1];
                let (u, v) = (b.x[i], b.x[i + 1]);
                let (un, vn) = (ck * u - sk * v, sk * u + ck * v);
                // The mean is averaged over the phase spread; the covariance
                // keeps the full rotation (the spread moves the phasor's
                // energy from the mean into the variance, it does not
                // remove it).
                b.x[i] = shrink[k - 1] * un;
                b.x[i + 1] = shrink[k - 1] * vn;
                f[(i, i)] = ck;
                f[(i, i + 1)] = -sk;
                f[(i + 1, i)] = sk;
                f[(i + 1, i + 1)] = ck;
                // ∂/∂ω of R(kωΔt)·x = kΔt·J·R·x, J = [[0, −1], [1, 0]].
                let kdt = k as f64 * dt;
                f[(i, 0)] = -kdt * vn;
                f[(i + 1, 0)] = kdt * un;
            }
        }
        let mut p = f * b.p * f.transpose();
        let (dt2, dt3) = (dt * dt, dt * dt * dt);
        for a in 0..3 {
            let i0 = base::<H>(a);
            p[(i0, i0)] += q.drift * dt3 / 3.0;
            p[(i0, i0 + 1)] += q.drift * dt2 / 2.0;
            p[(i0 + 1, i0)] += q.drift * dt2 / 2.0;
            p[(i0 + 1, i0 + 1)] += q.drift * dt;
        }
        // g = ∂x/∂θ: harmonic k moves by k·J·x_k under a phase shift θ, on
        // every axis at once.
        let mut g = SVector::<f64, N>::zeros();
        for a in 0..3 {
            for k in 1..=H {
                let i = harmonic::<H>(a, k);
                let kf = k as f64;
                g[i] = -kf * b.x[i + 1];
                g[i + 1] = kf * b.x[i];
                let qa = q.harmonic * self.harmonic_weight[k - 1] * dt;
                p[(i, i)] += qa;
                p[(i + 1, i + 1)] += qa;
            }
        }
        // The phase walk and the heart-rate walk integrated into the phase.
        p.ger(q.phase * dt + q.omega * dt3 / 3.0, &g, &g, 1.0);
        let cross = q.omega * dt2 / 2.0;
        for i in 1..N {
            p[(0, i)] += cross * g[i];
            p[(i, 0)] += cross * g[i];
        }
        p[(0, 0)] += q.omega * dt;
        b.p = (p + p.transpose()) * 0.5;
    }

    /// The measurement matrix: each axis sees its drift plus the cosine
    /// components of its harmonics.
    fn measurement_matrix() -> SMatrix<f64, 3, N> {
        let mut h = SMatrix::<f64, 3, N>::zeros();
        for a in 0..3 {
            h[(a, base::<H>(a))] = 1.0;
            for k in 1..=H {
                h[(a, harmonic::<H>(a, k))] = 1.0;
            }
        }
        h
    }

    /// The innovation, `P·Hᵀ` and the factorised innovation covariance of
    /// measurement `z` against `b`.
    #[allow(clippy::type_complexity)]
    fn innovate(
        &self,
        b: &Belief<N>,
        h: &SMatrix<f64, 3, N>,
        z: &Vector3<f64>,
    ) -> Option<(Vector3<f64>, SMatrix<f64, N, 3>, Cholesky<f64, Const<3>>)> {
        let innovation = z - h * b.x;
        let pht = b.p * h.transpose();
        let s = h * pht + Matrix3::from_diagonal_element(self.noise_var_m2);
        let chol = s.cholesky()?;
        Some((innovation, pht, chol))
    }

    /// The Kalman correction with the Joseph-form covariance update.
    fn correct(
        &self,
        b: &mut Belief<N>,
        h: &SMatrix<f64, 3, N>,
        pht: &SMatrix<f64, N, 3>,
        chol: &Cholesky<f64, Const<3>>,
        innovation: &Vector3<f64>,
    ) {
        // K = P Hᵀ S⁻¹ = (S⁻¹ H P)ᵀ.
        let k: SMatrix<f64, N, 3> = chol.solve(&pht.transpose()).transpose();
        b.x += k * innovation;
        b.x[0] = b.x[0].clamp(self.omega_min, self.omega_max);
        let a = SMatrix::<f64, N, N>::identity() - k * h;
        let p = a * b.p * a.transpose() + k * k.transpose() * self.noise_var_m2;
        b.p = (p + p.transpose()) * 0.5;
    }

    /// Tries to start the heart rate and the harmonics from the buffer.
    fn try_initialise(&self, st: &mut FourierEkfStateN<H, N>) -> bool {
        let c = &self.config;
        let span = st.buffer.span_s();
        if span < c.init_min_span_s {
            return false;
        }
        let Some(period) = detect_period(&st.buffer, c.heart_rate_min_hz, c.heart_rate_max_hz)
        else {
            return false;
        };
        if span < c.init_min_periods * period.period_s && !st.buffer.is_full() {
            return false;
        }
        let tau = core::f64::consts::TAU;
        let omega0 = (tau / period.period_s).clamp(self.omega_min, self.omega_max);
        // Least-squares scan of the harmonic-fit residual around omega0,
        // refined by a parabola through the best three.
        let mut rss = [f64::INFINITY; (2 * INIT_SCAN_HALF_WIDTH + 1) as usize];
        for (slot, j) in rss
            .iter_mut()
            .zip(-INIT_SCAN_HALF_WIDTH..=INIT_SCAN_HALF_WIDTH)
        {
            let omega = omega0 * (1.0 + INIT_SCAN_STEP * f64::from(j));
            if let Some(fit) = fit_harmonics(&st.buffer, H, omega, INIT_RIDGE) {
                *slot = fit.rss_m2;
            }
        }
        let Some((best, _)) = rss
            .iter()
            .enumerate()
            .min_by(|a, b| a.1.total_cmp(b.1))
            .filter(|(_, v)| v.is_finite())
        else {
            return false;
        };
        let mut step = best as f64 - f64::from(INIT_SCAN_HALF_WIDTH);
        if best > 0 && best + 1 < rss.len() {
            let (a, b, cc) = (rss[best - 1], rss[best], rss[best + 1]);
            let denom = a - 2.0 * b + cc;
            if denom > 0.0 {
                step += (0.5 * (a - cc) / denom).clamp(-0.5, 0.5);
            }
        }
        let omega = (omega0 * (1.0 + INIT_SCAN_STEP * step)).clamp(self.omega_min, self.omega_max);
        let Some(fit) = fit_harmonics(&st.buffer, H, omega, INIT_RIDGE) else {
            return false;
        };
        // Noise variance for the coefficient covariance: the larger of the
        // configured one and the fit's residual variance.
        let dof = (3 * fit.count).saturating_sub(3 * (3 + 2 * H)).max(1) as f64;
        let var = self.noise_var_m2.max(fit.rss_m2 / dof) * INIT_COVARIANCE_INFLATION;
        let mut x = SVector::<f64, N>::zeros();
        let mut p = SMatrix::<f64, N, N>::zeros();
        x[0] = omega;
        p[(0, 0)] = (INIT_RATE_REL_STD * omega).powi(2);
        // Batch columns [1, τ, τ², a_1, b_1, …] map to the state's
        // [c, s, u_1, v_1, …] with u_k = a_k, v_k = −b_k at τ = 0 (the
        // curvature is dropped).
        let mut map = [(0usize, 0usize, 1.0f64); DRIFT + 2 * MAX_HARMONICS];
        map[1] = (1, 1, 1.0);
        for k in 0..H {
            map[DRIFT + 2 * k] = (3 + 2 * k, DRIFT + 2 * k, 1.0);
            map[DRIFT + 1 + 2 * k] = (4 + 2 * k, DRIFT + 1 + 2 * k, -1.0);
        }
        let used = &map[..DRIFT + 2 * H];
        for a in 0..3 {
            let i0 = base::<H>(a);
            for &(col, off, sign) in used {
                x[i0 + off] = sign * fit.coef[a][col];
                for &(col2, off2, sign2) in used {
                    p[(i0 + off, i0 + off2)] =
                        sign * sign2 * var * fit.unit_covariance[(col, col2)];
                }
            }
        }
        if !(x.iter().all(|v| v.is_finite()) && p.iter().all(|v| v.is_finite())) {
            return false;
        }
        st.belief = Belief {
            x,
            p: (p + p.transpose()) * 0.5,
        };
        st.started = true;
        st.initialised = true;
        st.initialised_at_s = st.buffer.newest_time_s().unwrap_or(f64::NAN);
        st.nis_mean = 3.0;
        st.nis_fast = 1.0;
        st.noise_scale = 1.0;
        st.lost_since_s = None;
        st.consecutive_rejections = 0;
        st.converged = false;
        true
    }

    /// Back to warm-up (heart rate unknown), keeping the counters and the
    /// newest times.
    fn restart(&self, st: &mut FourierEkfStateN<H, N>) {
        let status = st.status;
        *st = self.initial_state();
        st.status = status;
    }

    /// The predicted motion and the per-axis position variance `dt` after
    /// the belief's time.
    fn predict_output(&self, st: &FourierEkfStateN<H, N>, dt: f64) -> (HeartSample, Vector3<f64>) {
        let b = &st.belief;
        let omega = b.x[0];
        let rot = harmonic_cos_sin::<H>(omega * dt);
        let q = self.densities(st.initialised, st.noise_scale);
        let shrink = Self::phase_shrink(b.p[(0, 0)], &q, dt);
        let mut out = HeartSample::default();
        // Rows: ∂p_a(now)/∂x.
        let mut g = SMatrix::<f64, 3, N>::zeros();
        let mut process_var = Vector3::zeros();
        for a in 0..3 {
            let i0 = base::<H>(a);
            let (c0, s0) = (b.x[i0], b.x[i0 + 1]);
            let mut pos = c0 + s0 * dt;
            // The drift's slope moves the position but is not reported as
            // velocity, as its curvature is not reported as acceleration
            // (module docs, "Velocity").
            let mut vel = 0.0;
            let mut acc = 0.0;
            g[(a, i0)] = 1.0;
            g[(a, i0 + 1)] = dt;
            let mut phase_gain = 0.0;
            let mut harmonic_var = 0.0;
            for k in 1..=H {
                let i = harmonic::<H>(a, k);
                let (ck, sk) = rot[k - 1];
                let (u, v) = (b.x[i], b.x[i + 1]);
                let (un, vn) = (ck * u - sk * v, sk * u + ck * v);
                let kf = k as f64;
                let kw = kf * omega;
                let m = shrink[k - 1];
                pos += m * un;
                vel -= m * kw * vn;
                acc -= m * kw * kw * un;
                g[(a, i)] = ck;
                g[(a, i + 1)] = -sk;
                g[(a, 0)] -= kf * dt * vn;
                phase_gain -= kf * vn;
                harmonic_var += q.harmonic * self.harmonic_weight[k - 1] * dt;
            }
            out.position_m[a] = pos;
            out.velocity_m_s[a] = vel;
            out.acceleration_m_s2[a] = acc;
            process_var[a] = q.drift * dt * dt * dt / 3.0
                + harmonic_var
                + (q.phase * dt + q.omega * dt * dt * dt / 3.0) * phase_gain * phase_gain;
        }
        let gp = g * b.p;
        let mut var = Vector3::zeros();
        for a in 0..3 {
            var[a] = (gp.row(a).dot(&g.row(a)) + process_var[a]).max(0.0);
        }
        (out, var)
    }

    /// Moves the process-noise factor towards consistent innovations: a
    /// running mean of NIS/3 above one widens the process noise, below one
    /// narrows it, multiplicatively, within the configured range.
    fn adapt(&self, st: &mut FourierEkfStateN<H, N>, d2: f64) {
        let c = &self.config;
        let r = (d2.min(c.gate_mahalanobis_sq) / 3.0).max(0.0);
        st.nis_fast += c.adapt_weight * (r - st.nis_fast);
        let factor = st.nis_fast.max(1e-3).powf(c.adapt_gain);
        st.noise_scale = (st.noise_scale * factor).clamp(c.noise_scale_min, c.noise_scale_max);
    }

    /// Updates `converged` (with hysteresis) and the loss-of-lock timer
    /// after an accepted measurement at capture time `t_s`; restarts the
    /// initialisation after a long loss.
    fn update_convergence(&self, st: &mut FourierEkfStateN<H, N>, t_s: f64) {
        let (_, var) = self.predict_output(st, 0.0);
        let std_3d = var.sum().sqrt();
        let limit = self.config.converged_position_std_m;
        let period_s = core::f64::consts::TAU / st.belief.x[0];
        if st.converged {
            if st.nis_mean > NIS_LOST || std_3d > 2.0 * limit {
                st.converged = false;
            }
        } else if t_s - st.initialised_at_s >= period_s
            && st.nis_mean < NIS_CONVERGED
            && std_3d <= limit
        {
            st.converged = true;
        }
        if st.nis_mean > NIS_LOST {
            let since = *st.lost_since_s.get_or_insert(t_s);
            if t_s - since > RELOCK_AFTER_S {
                self.restart(st);
            }
        } else {
            st.lost_since_s = None;
        }
    }

    /// Guards against locking onto half the heart rate. At `ω/2` the even
    /// harmonics of the model reproduce the heartbeat and the odd ones stay
    /// empty; when the odd harmonics carry less than [`SUBHARMONIC_RATIO`]
    /// of the even ones' energy, the rate is doubled and harmonic `2k`
    /// becomes harmonic `k` (with its covariance), the others restarting
    /// from a wide prior.
    fn correct_octave(b: &mut Belief<N>, omega_max: f64) {
        if H < 2 || 2.0 * b.x[0] > omega_max {
            return;
        }
        let energy = |k: usize| -> f64 {
            (0..3)
                .map(|a| {
                    let i = harmonic::<H>(a, k);
                    b.x[i] * b.x[i] + b.x[i + 1] * b.x[i + 1]
                })
                .sum()
        };
        let (mut odd, mut even) = (0.0, 0.0);
        for k in 1..=H {
            if k % 2 == 1 {
                odd += energy(k);
            } else {
                even += energy(k);
            }
        }
        if !(even > 0.0 && odd < SUBHARMONIC_RATIO * even) {
            return;
        }
        // Index map new -> old: ω and the drift stay, harmonic k comes from
        // harmonic 2k where there is one.
        let mut from = [None; N];
        from[0] = Some(0);
        for a in 0..3 {
            let i0 = base::<H>(a);
            from[i0] = Some(i0);
            from[i0 + 1] = Some(i0 + 1);
            for k in 1..=H / 2 {
                let (new, old) = (harmonic::<H>(a, k), harmonic::<H>(a, 2 * k));
                from[new] = Some(old);
                from[new + 1] = Some(old + 1);
            }
        }
        let scale = |i: usize| if i == 0 { 2.0 } else { 1.0 };
        let old = *b;
        for i in 0..N {
            b.x[i] = from[i].map_or(0.0, |o| scale(i) * old.x[o]);
            for j in 0..N {
                b.p[(i, j)] = match (from[i], from[j]) {
                    (Some(oi), Some(oj)) => scale(i) * scale(j) * old.p[(oi, oj)],
                    _ if i == j => OCTAVE_PRIOR_M.powi(2),
                    _ => 0.0,
                };
            }
        }
    }

    /// Starts the drift at the first measurement, at rest.
    fn start(&self, st: &mut FourierEkfStateN<H, N>, z: &Vector3<f64>) {
        for a in 0..3 {
            let i0 = base::<H>(a);
            st.belief.x[i0] = z[a];
            st.belief.x[i0 + 1] = 0.0;
            st.belief.p[(i0, i0)] = self.noise_var_m2;
            st.belief.p[(i0 + 1, i0 + 1)] = FIRST_SLOPE_STD_M_S.powi(2);
        }
        st.started = true;
    }
}

impl<const H: usize, const N: usize> HeartEstimator for FourierEkfN<H, N> {
    type State = FourierEkfStateN<H, N>;

    fn name(&self) -> &'static str {
        "fourier-ekf"
    }

    fn initial_state(&self) -> Self::State {
        FourierEkfN::initial_state(self)
    }

    /// Warm-up (heart rate unknown): the sample is buffered, then either the
    /// filter initialises from the buffer or the drift alone is updated,
    /// ungated. Tracking: predict to the capture time, gate, correct.
    fn update(&self, st: &mut Self::State, sample: &TrackingSample) -> UpdateOutcome {
        if let Err(why) = st.status.admit(sample) {
            return UpdateOutcome::Rejected(why);
        }
        let z = sample.position_m;
        let t = sample.capture_time_s;
        if !st.initialised {
            st.buffer.push(t, &z);
            if self.try_initialise(st) {
                st.status.accept(sample);
                return UpdateOutcome::Accepted;
            }
        }
        let (true, Some(t_prev)) = (st.started, st.status.newest_capture_time_s) else {
            self.start(st, &z);
            st.status.accept(sample);
            return UpdateOutcome::Accepted;
        };
        let q = self.densities(st.initialised, st.noise_scale);
        let mut b = st.belief;
        self.predict(&mut b, &q, t - t_prev);
        let h = Self::measurement_matrix();
        let Some((innovation, pht, chol)) = self.innovate(&b, &h, &z) else {
            self.restart(st);
            return UpdateOutcome::Rejected(Rejection::NonFinite);
        };
        let d2 = innovation.dot(&chol.solve(&innovation));
        if st.initialised {
            // A NaN distance fails the gate too.
            let passes = d2 <= self.config.gate_mahalanobis_sq;
            if !passes {
                if st.consecutive_rejections < self.config.max_consecutive_rejections {
                    st.consecutive_rejections += 1;
                    st.status.reject_outlier();
                    return UpdateOutcome::Rejected(Rejection::Outlier { mahalanobis_sq: d2 });
                }
                // A run of outliers is a change of the motion: widen, accept.
                b.p *= REJECTION_INFLATION;
                let Some((innovation, pht, chol)) = self.innovate(&b, &h, &z) else {
                    self.restart(st);
                    return UpdateOutcome::Rejected(Rejection::NonFinite);
                };
                self.correct(&mut b, &h, &pht, &chol, &innovation);
                st.converged = false;
                st.nis_mean = NIS_LOST;
            } else {
                self.correct(&mut b, &h, &pht, &chol, &innovation);
                st.nis_mean += NIS_WEIGHT * (d2 - st.nis_mean);
                self.adapt(st, d2);
            }
            Self::correct_octave(&mut b, self.omega_max);
        } else {
            self.correct(&mut b, &h, &pht, &chol, &innovation);
        }
        if !(b.x.iter().all(|v| v.is_finite()) && b.p.iter().all(|v| v.is_finite())) {
            self.restart(st);
            return UpdateOutcome::Rejected(Rejection::NonFinite);
        }
        st.belief = b;
        st.consecutive_rejections = 0;
        st.status.accept(sample);
        if st.initialised {
            self.update_convergence(st, t);
        }
        UpdateOutcome::Accepted
    }

    fn estimate(&self, st: &Self::State, now_s: f64) -> Estimate {
        if st.status.newest_capture_time_s.is_none() {
            return Estimate::empty(now_s);
        }
        let dt = st.status.horizon_s(now_s);
        let (motion, var) = self.predict_output(st, dt);
        Estimate {
            time_s: now_s,
            motion,
            position_std_m: var.map(f64::sqrt),
            converged: st.converged,
            tracking_stale: st.status.is_stale(now_s, self.stale_after_s),
            measurement_age_s: st.status.measurement_age_s(now_s),
            heart_rate_hz: st.initialised.then(|| st.heart_rate_hz()),
            rejected_outliers: st.status.rejected_outliers,
        }
    }

    fn status<'a>(&self, st: &'a Self::State) -> &'a TrackStatus {
        &st.status
    }
}
