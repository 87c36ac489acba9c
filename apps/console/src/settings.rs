//! `config/console.toml`: the timeouts and the keyboard console's settings.

use anyhow::{Result, bail};
use beatforce_app::{Timeouts, check_range, parse_toml};
use serde::Deserialize;
use std::path::Path;

/// The whole file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ConsoleSettings {
    pub startup_timeout_s: f64,
    pub tick_timeout_s: f64,
    pub keyboard: KeyboardSettings,
}

impl Default for ConsoleSettings {
    fn default() -> Self {
        let t = Timeouts::default();
        Self {
            startup_timeout_s: t.startup_timeout_s,
            tick_timeout_s: t.tick_timeout_s,
            keyboard: KeyboardSettings::default(),
        }
    }
}

/// `[keyboard]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct KeyboardSettings {
    /// Tip motion per master motion.
    pub motion_scale: f64,
    /// Master motion per key press, mm.
    pub key_step_mm: f64,
    /// Tangential workspace: ± this per axis around the home tip, mm.
    pub tangential_limit_mm: f64,
    /// Along the normal: [lo, hi] around the home tip, mm.
    pub normal_limits_mm: [f64; 2],
    /// Desired force step per key, N.
    pub force_step_n: f64,
    /// Largest desired force, N.
    pub max_force_n: f64,
    /// Setpoint smoothing limits (per axis).
    pub max_velocity_m_s: f64,
    pub max_acceleration_m_s2: f64,
    pub max_jerk_m_s3: f64,
    /// Screen refresh rate, Hz.
    pub refresh_hz: f64,
    /// The surface normal axis (0 x, 1 y, 2 z): the scenario's
    /// `tissue.unilateral_axis`, not a key of the file.
    #[serde(skip)]
    pub normal_axis: usize,
}

impl Default for KeyboardSettings {
    fn default() -> Self {
        Self {
            motion_scale: 0.2,
            key_step_mm: 5.0,
            tangential_limit_mm: 30.0,
            normal_limits_mm: [-20.0, 20.0],
            force_step_n: 0.5,
            max_force_n: 8.0,
            max_velocity_m_s: 0.02,
            max_acceleration_m_s2: 0.2,
            max_jerk_m_s3: 5.0,
            refresh_hz: 20.0,
            normal_axis: 2,
        }
    }
}

impl KeyboardSettings {
    /// The two axes of the tangential plane.
    pub fn tangential_axes(&self) -> [usize; 2] {
        match self.normal_axis {
            0 => [1, 2],
            1 => [0, 2],
            _ => [0, 1],
        }
    }
}

impl ConsoleSettings {
    pub fn from_toml(text: &str, file: &str) -> Result<Self> {
        let s: Self = parse_toml(text, file)?;
        check_range(file, "startup_timeout_s", s.startup_timeout_s, 0.0, 3600.0)?;
        check_range(file, "tick_timeout_s", s.tick_timeout_s, 0.0, 3600.0)?;
        let k = &s.keyboard;
        let r = |key: &str, v: f64, lo: f64, hi: f64| {
            check_range(file, &format!("keyboard.{key}"), v, lo, hi)
        };
        r("motion_scale", k.motion_scale, 0.0, 1.0)?;
        r("key_step_mm", k.key_step_mm, 0.0, 100.0)?;
        r("tangential_limit_mm", k.tangential_limit_mm, 0.0, 100.0)?;
        r("force_step_n", k.force_step_n, 0.0, 10.0)?;
        r("max_force_n", k.max_force_n, 0.0, 10.0)?;
        r("max_velocity_m_s", k.max_velocity_m_s, 0.0, 1.0)?;
        r("max_acceleration_m_s2", k.max_acceleration_m_s2, 0.0, 100.0)?;
        r("max_jerk_m_s3", k.max_jerk_m_s3, 0.0, 10000.0)?;
        r("refresh_hz", k.refresh_hz, 0.0, 200.0)?;
        let [lo, hi] = k.normal_limits_mm;
        if !(lo.is_finite() && hi.is_finite() && lo <= 0.0 && 0.0 <= hi && hi - lo <= 200.0) {
            bail!(
                "{file}: keyboard.normal_limits_mm = [{lo}, {hi}] is out of range (lo ≤ 0 ≤ hi, span ≤ 200)"
            );
        }
        Ok(s)
    }

    pub fn load(path: Option<&Path>) -> Result<Self> {
        beatforce_app::load_toml(path, Self::from_toml)
    }

    pub fn timeouts(&self) -> Timeouts {
        Timeouts {
            startup_timeout_s: self.startup_timeout_s,
            tick_timeout_s: self.tick_timeout_s,
        }
    }
}
