//! The emulated da Vinci tracking and estimator flags, shared by `beatforce
//! heart estimate`, `beatforce simulate --heart-estimated`, the
//! `davinci-tracker` and the `heart-estimator` processes.

use anyhow::{Context, Result, bail};
use beatforce_estimate::{AnyEstimator, ESTIMATOR_NAMES, EstimatorConfig, estimator_by_name};
use beatforce_heart::{HeartSource, TrackerConfig};

/// The emulated da Vinci tracking and the estimator on it: the flags of
/// `heart estimate` and of `simulate --heart-estimated`.
#[derive(clap::Args)]
pub struct TrackingArgs {
    /// Estimator: fourier-ekf (the main one), extrapolate or kalman-ca.
    #[arg(long, default_value = "fourier-ekf")]
    pub estimator: String,
    /// Tracking frame rate, Hz.
    #[arg(long, default_value_t = 25.0)]
    pub rate_hz: f64,
    /// Tracking latency, ms.
    #[arg(long, default_value_t = 50.0)]
    pub latency_ms: f64,
    /// Added tracking noise per axis, mm (default: 0 for a recording, which
    /// carries its own, 0.2 for a synthetic heart).
    #[arg(long)]
    pub noise_mm: Option<f64>,
    /// Probability of a dropped frame.
    #[arg(long, default_value_t = 0.0)]
    pub dropout: f64,
    /// Time over which the estimate's feed-forward fades in once usable, s.
    #[arg(long, default_value_t = 0.25)]
    pub blend_s: f64,
}

impl TrackingArgs {
    /// The tracker these flags describe, for `source`, seeded with `seed`.
    pub fn tracker(&self, source: &HeartSource, seed: u64) -> TrackerConfig {
        TrackerConfig {
            frame_rate_hz: self.rate_hz,
            latency_s: self.latency_ms * 1e-3,
            noise_std_m: self
                .noise_mm
                .map_or(source.default_tracking_noise_m(), |n| n * 1e-3),
            drop_probability: self.dropout,
            seed,
            ..TrackerConfig::default()
        }
    }

    /// The named estimator, configured for the tracker's frame rate (and
    /// `--blend-s` checked: (0, 10] s).
    pub fn estimator(&self) -> Result<AnyEstimator> {
        if !(self.blend_s.is_finite() && self.blend_s > 0.0 && self.blend_s <= 10.0) {
            bail!("--blend-s {}: out of range (0, 10]", self.blend_s);
        }
        if !ESTIMATOR_NAMES.contains(&self.estimator.as_str()) {
            bail!(
                "--estimator {}: unknown ({})",
                self.estimator,
                ESTIMATOR_NAMES.join(", ")
            );
        }
        let config = EstimatorConfig {
            frame_period_s: 1.0 / self.rate_hz,
            ..EstimatorConfig::default()
        };
        estimator_by_name(&self.estimator, &config).context("estimator")
    }
}
