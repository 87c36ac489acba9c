//! Configuration of the estimators, with validation.
//!
//! Every field has a default that serves strictly periodic, heart-rate
//! varying and recorded in vivo motion alike; nothing is tuned per
//! recording. The defaults assume the da Vinci tracker: 25 frames/s, 0.2–0.3
//! mm noise per axis.

use serde::{Deserialize, Serialize};

/// A configuration value that cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    /// A value outside its allowed range (non-finite values included).
    #[error("{name} = {value} is out of range {range}")]
    OutOfRange {
        /// The key as the user writes it.
        name: &'static str,
        /// The rejected value.
        value: f64,
        /// The allowed range, for the message.
        range: &'static str,
    },
    /// Two values that are valid alone but not together.
    #[error("inconsistent configuration: {0}")]
    Inconsistent(&'static str),
}

/// `value` if it is finite and strictly positive.
pub(crate) fn positive(name: &'static str, value: f64) -> Result<f64, ConfigError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(ConfigError::OutOfRange {
            name,
            value,
            range: "(0, inf)",
        })
    }
}

/// `value` if it is finite and not negative.
pub(crate) fn non_negative(name: &'static str, value: f64) -> Result<f64, ConfigError> {
    if value.is_finite() && value >= 0.0 {
        Ok(value)
    } else {
        Err(ConfigError::OutOfRange {
            name,
            value,
            range: "[0, inf)",
        })
    }
}

/// `value` if it is finite and in `[lo, hi]`.
pub(crate) fn within(
    name: &'static str,
    value: f64,
    lo: f64,
    hi: f64,
    range: &'static str,
) -> Result<f64, ConfigError> {
    if value.is_finite() && (lo..=hi).contains(&value) {
        Ok(value)
    } else {
        Err(ConfigError::OutOfRange { name, value, range })
    }
}

/// Settings shared by every estimator, plus each estimator's own section.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EstimatorConfig {
    /// Nominal period between tracking frames, s (25 frames/s: 0.04).
    pub frame_period_s: f64,
    /// `tracking_stale` is raised when no measurement was accepted for more
    /// than this many frame periods (default 3).
    pub stale_after_frames: f64,
    /// Standard deviation of the tracker's noise per axis, m.
    pub measurement_noise_m: f64,
    /// The `fourier-ekf` section.
    pub fourier_ekf: FourierEkfConfig,
    /// The `kalman-ca` section.
    pub kalman_ca: KalmanCaConfig,
}

impl Default for EstimatorConfig {
    fn default() -> Self {
        Self {
            frame_period_s: 0.04,
            stale_after_frames: 3.0,
            measurement_noise_m: 0.25e-3,
            fourier_ekf: FourierEkfConfig::default(),
            kalman_ca: KalmanCaConfig::default(),
        }
    }
}

impl EstimatorConfig {
    /// The staleness threshold, s.
    pub fn stale_after_s(&self) -> f64 {
        self.frame_period_s * self.stale_after_frames
    }

    /// Checks the shared settings (each estimator checks its own section
    /// when it is built).
    pub fn validated(self) -> Result<Self, ConfigError> {
        within(
            "frame_period_s",
            self.frame_period_s,
            1e-3,
            1.0,
            "[0.001, 1]",
        )?;
        within(
            "stale_after_frames",
            self.stale_after_frames,
            0.5,
            1000.0,
            "[0.5, 1000]",
        )?;
        within(
            "measurement_noise_m",
            self.measurement_noise_m,
            1e-6,
            0.1,
            "[1e-6, 0.1]",
        )?;
        Ok(self)
    }
}

/// Settings of the `fourier-ekf` estimator. Process-noise densities are
/// continuous-time (a random walk of density `σ` grows by `σ·sqrt(t)`) and
/// nominal: the filter multiplies their variances by its adaptive factor,
/// which the innovations keep within `[noise_scale_min, noise_scale_max]`.
///
/// ## How the defaults were chosen
/// Because the adaptive factor rescales every density, what the defaults
/// set is the *split* of the process noise between the heart rate, the
/// heart phase, the beat's shape and the drift, and how fast the factor
/// moves. They were chosen by a search scored on the velocity error of the
/// in vivo recording (25 frames/s, 50 ms late), constrained by the position
/// errors of the synthetic 60, 90 (strictly periodic) and 110 bpm hearts,
/// seeds 1 to 3, and by every scenario of this crate's tests; then rounded
/// and checked to lie on a plateau (`docs/ESTIMATION.md` has the figures).
/// What matters is the beat's shape: its coefficients walk five times
/// slower than they used to, so that the velocity, which weighs harmonic k
/// by `kω`, does not carry their jitter; the beat-to-beat variability is
/// left to the coherent phase walk and the heart-rate walk.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FourierEkfConfig {
    /// Lowest heart rate the filter admits, Hz (physiological: 0.5).
    pub heart_rate_min_hz: f64,
    /// Highest heart rate the filter admits, Hz (physiological: 3).
    pub heart_rate_max_hz: f64,
    /// Random walk of the heart rate, Hz/√s.
    pub heart_rate_walk_hz_per_sqrt_s: f64,
    /// Random walk of the heart phase, rad/√s (beat-to-beat jitter; default
    /// 0.37). With the slow shape walk this is the value to be careful
    /// with: from 0.45 on, the heart-rate error left by the initialisation
    /// decays more slowly (the phase walk absorbs the phase drift it
    /// causes) and a clean sinusoid's position error grows by half; 0.30
    /// costs 3 % of the 110 bpm heart's position.
    pub phase_walk_rad_per_sqrt_s: f64,
    /// Random walk of each Fourier coefficient of the fundamental, m/√s
    /// (default 0.02 mm/√s: the beat's shape changes over tens of beats; a
    /// faster walk puts the coefficients' jitter into the velocity, 0.1
    /// mm/√s makes the in vivo velocity error 4 % larger).
    pub harmonic_walk_m_per_sqrt_s: f64,
    /// Harmonic k's coefficient walk has the variance of the fundamental's
    /// times `k^-harmonic_walk_exponent` (heart motion's spectrum decays).
    pub harmonic_walk_exponent: f64,
    /// White-acceleration density of the slow drift (respiration and
    /// baseline), m/s²/√Hz. Its slope is not reported as velocity (see
    /// [`crate::fourier_ekf`]).
    pub drift_accel_m_s2_per_sqrt_hz: f64,
    /// Innovation gate: a measurement whose squared Mahalanobis distance
    /// exceeds this is rejected (χ², 3 degrees of freedom).
    pub gate_mahalanobis_sq: f64,
    /// After this many consecutive rejections the next measurement is
    /// accepted with an inflated covariance (the motion changed, not the
    /// tracker).
    pub max_consecutive_rejections: u32,
    /// Shortest span of measurements the heart rate is initialised from, s.
    pub init_min_span_s: f64,
    /// The heart rate is initialised once the span covers this many
    /// detected periods (or the buffer is full).
    pub init_min_periods: f64,
    /// `converged` needs the 3D position standard deviation below this, m.
    pub converged_position_std_m: f64,
    /// Smallest adaptive factor on the process-noise variances.
    pub noise_scale_min: f64,
    /// Largest adaptive factor on the process-noise variances.
    pub noise_scale_max: f64,
    /// Weight of the newest innovation in the running NIS mean that drives
    /// the adaptive factor.
    pub adapt_weight: f64,
    /// Exponent of the multiplicative adaptation per measurement: the
    /// factor is multiplied by `(running mean NIS / 3)^adapt_gain`
    /// (default 0.015: the factor moves by e in about 4 s of NIS twice its
    /// expectation, so that it follows the motion's character rather than
    /// single irregular beats; 0.03 costs 7 % of the strictly periodic
    /// heart's position and 2 % of the in vivo one; 0.01 keeps the filter
    /// loose for longer after its initialisation, and a clean sinusoid's
    /// heart-rate error decays more slowly).
    pub adapt_gain: f64,
}

impl Default for FourierEkfConfig {
    fn default() -> Self {
        Self {
            heart_rate_min_hz: 0.5,
            heart_rate_max_hz: 3.0,
            heart_rate_walk_hz_per_sqrt_s: 0.05,
            phase_walk_rad_per_sqrt_s: 0.37,
            harmonic_walk_m_per_sqrt_s: 0.02e-3,
            harmonic_walk_exponent: 1.0,
            drift_accel_m_s2_per_sqrt_hz: 2e-3,
            gate_mahalanobis_sq: 25.0,
            max_consecutive_rejections: 3,
            init_min_span_s: 2.0,
            init_min_periods: 2.5,
            converged_position_std_m: 0.5e-3,
            noise_scale_min: 0.03,
            noise_scale_max: 4.0,
            adapt_weight: 0.05,
            adapt_gain: 0.015,
        }
    }
}

impl FourierEkfConfig {
    /// `self` if every value is in range and the heart-rate band is
    /// non-empty.
    pub fn validated(self) -> Result<Self, ConfigError> {
        within(
            "fourier_ekf.heart_rate_min_hz",
            self.heart_rate_min_hz,
            0.1,
            10.0,
            "[0.1, 10]",
        )?;
        within(
            "fourier_ekf.heart_rate_max_hz",
            self.heart_rate_max_hz,
            0.1,
            10.0,
            "[0.1, 10]",
        )?;
        if self.heart_rate_max_hz < 1.2 * self.heart_rate_min_hz {
            return Err(ConfigError::Inconsistent(
                "fourier_ekf.heart_rate_max_hz must be at least 1.2 x heart_rate_min_hz",
            ));
        }
        non_negative(
            "fourier_ekf.heart_rate_walk_hz_per_sqrt_s",
            self.heart_rate_walk_hz_per_sqrt_s,
        )?;
        non_negative(
            "fourier_ekf.phase_walk_rad_per_sqrt_s",
            self.phase_walk_rad_per_sqrt_s,
        )?;
        non_negative(
            "fourier_ekf.harmonic_walk_m_per_sqrt_s",
            self.harmonic_walk_m_per_sqrt_s,
        )?;
        within(
            "fourier_ekf.harmonic_walk_exponent",
            self.harmonic_walk_exponent,
            0.0,
            8.0,
            "[0, 8]",
        )?;
        non_negative(
            "fourier_ekf.drift_accel_m_s2_per_sqrt_hz",
            self.drift_accel_m_s2_per_sqrt_hz,
        )?;
        within(
            "fourier_ekf.gate_mahalanobis_sq",
            self.gate_mahalanobis_sq,
            1.0,
            1e12,
            "[1, 1e12]",
        )?;
        within(
            "fourier_ekf.init_min_span_s",
            self.init_min_span_s,
            0.5,
            60.0,
            "[0.5, 60]",
        )?;
        within(
            "fourier_ekf.init_min_periods",
            self.init_min_periods,
            1.0,
            10.0,
            "[1, 10]",
        )?;
        positive(
            "fourier_ekf.converged_position_std_m",
            self.converged_position_std_m,
        )?;
        within(
            "fourier_ekf.noise_scale_min",
            self.noise_scale_min,
            1e-4,
            1e4,
            "[1e-4, 1e4]",
        )?;
        within(
            "fourier_ekf.noise_scale_max",
            self.noise_scale_max,
            1e-4,
            1e4,
            "[1e-4, 1e4]",
        )?;
        if self.noise_scale_max < self.noise_scale_min {
            return Err(ConfigError::Inconsistent(
                "fourier_ekf.noise_scale_max must not be below noise_scale_min",
            ));
        }
        within(
            "fourier_ekf.adapt_weight",
            self.adapt_weight,
            0.0,
            1.0,
            "[0, 1]",
        )?;
        within(
            "fourier_ekf.adapt_gain",
            self.adapt_gain,
            0.0,
            1.0,
            "[0, 1]",
        )?;
        Ok(self)
    }
}

/// Settings of the `kalman-ca` baseline.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct KalmanCaConfig {
    /// White-jerk density driving the constant-acceleration model,
    /// m/s³/√Hz.
    pub jerk_m_s3_per_sqrt_hz: f64,
    /// `converged` needs the 3D position standard deviation below this, m.
    pub converged_position_std_m: f64,
}

impl Default for KalmanCaConfig {
    fn default() -> Self {
        Self {
            jerk_m_s3_per_sqrt_hz: 0.3,
            converged_position_std_m: 1e-3,
        }
    }
}

impl KalmanCaConfig {
    /// `self` if every value is in range.
    pub fn validated(self) -> Result<Self, ConfigError> {
        positive(
            "kalman_ca.jerk_m_s3_per_sqrt_hz",
            self.jerk_m_s3_per_sqrt_hz,
        )?;
        positive(
            "kalman_ca.converged_position_std_m",
            self.converged_position_std_m,
        )?;
        Ok(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_bad_values_name_their_key() {
        let c = EstimatorConfig::default();
        assert_eq!(c.validated(), Ok(c));
        assert_eq!(c.fourier_ekf.validated(), Ok(c.fourier_ekf));
        assert_eq!(c.kalman_ca.validated(), Ok(c.kalman_ca));
        assert!((c.stale_after_s() - 0.12).abs() < 1e-12);
        let bad = EstimatorConfig {
            measurement_noise_m: f64::NAN,
            ..c
        };
        let err = bad.validated().unwrap_err();
        assert!(
            err.to_string()
                .starts_with("measurement_noise_m = NaN is out of range"),
            "{err}"
        );
        let bad = FourierEkfConfig {
            heart_rate_min_hz: 2.0,
            heart_rate_max_hz: 2.1,
            ..FourierEkfConfig::default()
        };
        assert!(matches!(bad.validated(), Err(ConfigError::Inconsistent(_))));
        let bad = FourierEkfConfig {
            gate_mahalanobis_sq: 0.0,
            ..FourierEkfConfig::default()
        };
        assert!(
            bad.validated()
                .unwrap_err()
                .to_string()
                .contains("fourier_ekf.gate_mahalanobis_sq")
        );
        let bad = KalmanCaConfig {
            jerk_m_s3_per_sqrt_hz: -1.0,
            ..KalmanCaConfig::default()
        };
        assert!(bad.validated().is_err());
    }

    #[test]
    fn reads_partial_json_and_refuses_unknown_keys() {
        let c: EstimatorConfig = serde_json::from_str(
            r#"{"frame_period_s": 0.0333, "fourier_ekf": {"heart_rate_max_hz": 2.5}}"#,
        )
        .unwrap();
        assert_eq!(c.frame_period_s, 0.0333);
        assert_eq!(c.fourier_ekf.heart_rate_max_hz, 2.5);
        assert_eq!(c.fourier_ekf.heart_rate_min_hz, 0.5);
        assert!(serde_json::from_str::<EstimatorConfig>(r#"{"frame_period": 0.04}"#).is_err());
        let text = serde_json::to_string(&EstimatorConfig::default()).unwrap();
        assert_eq!(
            serde_json::from_str::<EstimatorConfig>(&text).unwrap(),
            EstimatorConfig::default()
        );
    }
}
