//! The session's flags, as the `beatforce.session` metadata record.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Which heart input the session's controller was fed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RecordedHeartFeed {
    /// The estimator's `heart/estimate`.
    #[default]
    Estimate,
    /// The simulated plant's ground truth `heart/measured_cp`.
    Truth,
    /// No heart feed-forward.
    None,
}

/// Where the session's desired force came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RecordedDesiredForce {
    /// The console's `desired_force_n`.
    #[default]
    Console,
    /// The scenario's command schedule.
    Scenario,
}

impl RecordedHeartFeed {
    /// Every value.
    pub const ALL: [Self; 3] = [Self::Estimate, Self::Truth, Self::None];
    /// The flag / metadata spelling.
    pub fn name(self) -> &'static str {
        match self {
            Self::Estimate => "estimate",
            Self::Truth => "truth",
            Self::None => "none",
        }
    }
    /// The value spelled `s`.
    pub fn from_name(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|v| v.name() == s)
    }
}

impl RecordedDesiredForce {
    /// Every value.
    pub const ALL: [Self; 2] = [Self::Console, Self::Scenario];
    /// The flag / metadata spelling.
    pub fn name(self) -> &'static str {
        match self {
            Self::Console => "console",
            Self::Scenario => "scenario",
        }
    }
    /// The value spelled `s`.
    pub fn from_name(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|v| v.name() == s)
    }
}

/// The flags a session was run with: enough for `beatforce replay` to
/// rebuild its scenario and controller.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SessionMeta {
    /// `--scenario`: a bundled name or a TOML path.
    pub scenario: String,
    /// `--heart` override (None: the scenario's).
    pub heart: Option<String>,
    /// `--duration` override, s (None: the scenario's).
    pub duration_s: Option<f64>,
    /// `--lockstep`.
    pub lockstep: bool,
    /// The control law name (`kb-dob`, `paper`, …).
    pub controller: String,
    /// The heart input the controller used.
    pub heart_input: RecordedHeartFeed,
    /// Where the desired force came from.
    pub desired_force: RecordedDesiredForce,
    /// `--estimator`.
    pub estimator: String,
    /// `--rate-hz`, tracking frame rate, Hz.
    pub rate_hz: f64,
    /// `--latency-ms`, tracking latency, ms.
    pub latency_ms: f64,
    /// `--noise-mm` (None: the source's default).
    pub noise_mm: Option<f64>,
    /// `--dropout`, probability of a dropped frame.
    pub dropout: f64,
    /// `--blend-s`, feed-forward fade-in, s.
    pub blend_s: f64,
    /// `--prefix`, the iceoryx2 session prefix.
    pub prefix: String,
    /// The recorder's beatforce version.
    pub beatforce_version: String,
}

impl SessionMeta {
    /// A plausible session (docs and tests).
    pub fn example() -> Self {
        Self {
            scenario: "paper-fig6".into(),
            heart: None,
            duration_s: Some(2.0),
            lockstep: true,
            controller: "kb-dob".into(),
            heart_input: RecordedHeartFeed::Estimate,
            desired_force: RecordedDesiredForce::Console,
            estimator: "fourier-ekf".into(),
            rate_hz: 25.0,
            latency_ms: 50.0,
            noise_mm: None,
            dropout: 0.0,
            blend_s: 0.25,
            prefix: "bf".into(),
            beatforce_version: env!("CARGO_PKG_VERSION").into(),
        }
    }

    /// One metadata key per field, each value the field's JSON text.
    pub(crate) fn to_map(&self) -> Result<BTreeMap<String, String>, String> {
        let v = serde_json::to_value(self).map_err(|e| e.to_string())?;
        let serde_json::Value::Object(fields) = v else {
            return Err("not an object".into());
        };
        Ok(fields
            .into_iter()
            .map(|(k, v)| (k, v.to_string()))
            .collect())
    }

    /// The inverse of [`Self::to_map`] (unknown and missing keys are errors).
    pub(crate) fn from_map(map: &BTreeMap<String, String>) -> Result<Self, String> {
        let mut fields = serde_json::Map::new();
        for (k, v) in map {
            let value: serde_json::Value =
                serde_json::from_str(v).map_err(|e| format!("key `{k}`: {e}"))?;
            fields.insert(k.clone(), value);
        }
        serde_json::from_value(serde_json::Value::Object(fields)).map_err(|e| e.to_string())
    }
}
