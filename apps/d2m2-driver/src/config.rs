//! The driver's settings file (`config/d2m2-driver.toml`): what is not in
//! the scenario. Strict (`deny_unknown_fields`), every key optional (the
//! defaults equal the shipped file), every value range-checked with a
//! one-line error naming the file, the key and the allowed range.

use anyhow::Result;
use beatforce_app::{Timeouts, check_range, check_range_closed, load_toml, parse_toml};
use serde::Deserialize;
use std::path::Path;

/// The driver's settings.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DriverConfig {
    /// Seconds to wait for the force controller at start-up, (0, 3600].
    pub startup_timeout_s: f64,
    /// Lockstep: seconds to wait for the command answering one tick, (0, 3600].
    pub tick_timeout_s: f64,
    /// Real time: seconds without a usable command after which the driver
    /// disables the robot for the rest of the session, [0.001, 10].
    pub command_timeout_s: f64,
    /// Real time: after this many consecutive deadline misses the hold
    /// torque replaces the commands (the misses before it apply the last
    /// good command again; 0 or 1: hold at the first miss). [0, 1000].
    pub hold_after_missed: u32,
    /// Real time: joint damping of the hold torque `τ = g(q) − d·q̇`,
    /// N·m·s/rad, [0, 0.9].
    pub hold_damping_nm_s_per_rad: f64,
}

impl Default for DriverConfig {
    fn default() -> Self {
        let t = Timeouts::default();
        Self {
            startup_timeout_s: t.startup_timeout_s,
            tick_timeout_s: t.tick_timeout_s,
            command_timeout_s: 0.03,
            hold_after_missed: 3,
            hold_damping_nm_s_per_rad: 0.2,
        }
    }
}

impl DriverConfig {
    /// Parses and validates `text` (`file` names it in errors).
    pub fn from_toml(text: &str, file: &str) -> Result<Self> {
        let c: Self = parse_toml(text, file)?;
        check_range(file, "startup_timeout_s", c.startup_timeout_s, 0.0, 3600.0)?;
        check_range(file, "tick_timeout_s", c.tick_timeout_s, 0.0, 3600.0)?;
        check_range_closed(file, "command_timeout_s", c.command_timeout_s, 0.001, 10.0)?;
        check_range_closed(
            file,
            "hold_after_missed",
            f64::from(c.hold_after_missed),
            0.0,
            1000.0,
        )?;
        check_range_closed(
            file,
            "hold_damping_nm_s_per_rad",
            c.hold_damping_nm_s_per_rad,
            0.0,
            0.9,
        )?;
        Ok(c)
    }

    /// Reads and validates the file at `path`, or the defaults without one.
    pub fn load(path: Option<&Path>) -> Result<Self> {
        load_toml(path, Self::from_toml)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SHIPPED: &str = include_str!("../../../config/d2m2-driver.toml");

    #[test]
    fn the_shipped_file_is_the_defaults() {
        assert_eq!(
            DriverConfig::from_toml(SHIPPED, "d2m2-driver.toml").unwrap(),
            DriverConfig::default()
        );
        // The lockstep keys still read as the shared `Timeouts`, too.
        let t = DriverConfig::default();
        assert_eq!(t.startup_timeout_s, Timeouts::default().startup_timeout_s);
        assert_eq!(t.tick_timeout_s, Timeouts::default().tick_timeout_s);
        assert_eq!(DriverConfig::from_toml("", "x").unwrap(), t);
    }

    #[test]
    fn unknown_keys_and_bad_values_are_one_line_errors() {
        for (text, needle) in [
            ("hold_after = 3", "unknown field `hold_after`"),
            (
                "startup_timeout_s = 0.0",
                "x.toml: startup_timeout_s = 0 is out of range (0, 3600]",
            ),
            (
                "tick_timeout_s = 1e9",
                "x.toml: tick_timeout_s = 1000000000 is out of range (0, 3600]",
            ),
            (
                "command_timeout_s = 0.0",
                "x.toml: command_timeout_s = 0 is out of range [0.001, 10]",
            ),
            (
                "command_timeout_s = nan",
                "x.toml: command_timeout_s = NaN is out of range [0.001, 10]",
            ),
            (
                "hold_after_missed = 1001",
                "x.toml: hold_after_missed = 1001 is out of range [0, 1000]",
            ),
            ("hold_after_missed = -1", "x.toml: "),
            ("hold_after_missed = 2.5", "x.toml: "),
            (
                "hold_damping_nm_s_per_rad = -0.1",
                "x.toml: hold_damping_nm_s_per_rad = -0.1 is out of range [0, 0.9]",
            ),
            ("hold_damping_nm_s_per_rad = 5", "x.toml: "),
            ("command_timeout_s = \"fast\"", "x.toml: "),
        ] {
            let err = DriverConfig::from_toml(text, "x.toml")
                .unwrap_err()
                .to_string();
            assert!(err.contains(needle), "{text}: {err}");
            assert!(!err.contains('\n'), "{err}");
        }
        let c =
            DriverConfig::from_toml("hold_after_missed = 0\ncommand_timeout_s = 10", "x").unwrap();
        assert_eq!((c.hold_after_missed, c.command_timeout_s), (0, 10.0));
    }

    /// The shipped damping is a well-damped zero-order hold on every joint
    /// of the model at home: `d·h/M_ii < 1/2` (see the file's comment).
    #[test]
    fn the_hold_damping_suits_the_model() {
        let robot = beatforce_d2m2::D2m2::default_model().unwrap();
        let m = robot.mass_matrix(&robot.home_rad());
        let h = 0.0007;
        let d = DriverConfig::default().hold_damping_nm_s_per_rad;
        for i in 0..5 {
            let ratio = d * h / m[(i, i)];
            eprintln!(
                "joint {}: M = {:.2e} kg m², d h / M = {ratio:.3}, tau = {:.1} ms",
                i + 1,
                m[(i, i)],
                1e3 * m[(i, i)] / d
            );
            assert!(ratio > 0.0 && ratio < 0.5, "joint {}: {ratio}", i + 1);
        }
    }

    #[test]
    fn a_missing_file_names_itself() {
        let err = DriverConfig::load(Some(Path::new("/no/such/d2m2-driver.toml")))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("/no/such/d2m2-driver.toml: cannot read"),
            "{err}"
        );
    }
}
