//! Scenarios: the TOML files of `config/scenarios/`, parsed strictly
//! (`deny_unknown_fields`) and validated with errors that name the file, the
//! key and the allowed range.

use beatforce_control::LawKind;
use beatforce_tissue::KelvinBoltzmannParams;
use serde::Deserialize;

/// A simulation scenario.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Name, for reports.
    pub name: String,
    /// Length, s.
    pub duration_s: f64,
    /// Controller period, s (paper: 0.7 ms).
    pub control_period_s: f64,
    /// Plant integration steps per control period.
    pub plant_substeps: usize,
    /// Seed of every random draw (sensor noise, synthetic heart).
    pub seed: u64,
    /// The force command.
    pub command: Command,
    /// The heart motion.
    pub heart: Heart,
    /// The true tissue.
    pub tissue: Tissue,
    /// The controller.
    pub controller: Controller,
    /// The force sensor.
    pub sensor: Sensor,
    /// The robot and the contact geometry.
    pub robot: Robot,
    /// What is measured.
    pub metrics: Metrics,
    /// A console-driven run: the surgeon's script drives the blended
    /// position / contact-force controller (absent: the force controller
    /// on the [`Command`]).
    #[serde(default)]
    pub console: Option<Console>,
    /// The console script's text, read by [`Scenario::load`] /
    /// [`Scenario::bundled`] (or set by the caller).
    #[serde(skip)]
    pub console_script: Option<String>,
}

/// A console-driven run.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Console {
    /// The surgeon's timeline (`crate::console`): a bundled script by its
    /// repository path, or a path relative to the working directory.
    pub script: String,
    /// How far below the tool the surface starts along the normal, m
    /// (default 0.01).
    #[serde(default = "default_gap")]
    pub surface_gap_m: f64,
    /// Left out of `normal_force_rms_n` after each force change, s (default 0.3).
    #[serde(default = "default_settle")]
    pub settle_s: f64,
}

fn default_gap() -> f64 {
    0.01
}

fn default_settle() -> f64 {
    0.3
}

fn default_tangential() -> String {
    "tissue".to_owned()
}

/// The desired force: a step, then pulses on top.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Command {
    /// When the step is applied, s.
    pub step_time_s: f64,
    /// Step amplitude per axis, N.
    pub force_n: [f64; 3],
    /// Amplitude of the pulses added to the step, N (0: none).
    pub pulse_amplitude_n: f64,
    /// First rising edge, s.
    pub pulse_start_s: f64,
    /// Pulse width, s.
    pub pulse_width_s: f64,
    /// Pulse period, s, in [`MIN_PULSE_PERIOD_S`], 3600].
    pub pulse_period_s: f64,
}

/// The shortest pulse period a scenario may ask for, s: a 100 Hz pulse train
/// is far beyond the force loop's bandwidth already, and every pulse edge is
/// a settling window of the metrics (a period of 1e-300 s asked for ~1e303
/// of them, and hung the simulator).
pub const MIN_PULSE_PERIOD_S: f64 = 0.01;

/// Where the heart motion comes from.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Heart {
    /// `none`, `synthetic` (the generator's defaults, seeded by the
    /// scenario's seed), or a path to a CSV/MCAP recording (relative to the
    /// working directory).
    pub source: String,
    /// When the motion is introduced, s.
    pub start_s: f64,
    /// Smooth onset, s (0: a hard start).
    pub onset_s: f64,
}

/// The true tissue (Kelvin-Boltzmann per axis, non-coupled, as in the paper).
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Tissue {
    /// γ, N/m.
    pub gamma_n_per_m: f64,
    /// β, N·s/m.
    pub beta_n_s_per_m: f64,
    /// α, s.
    pub alpha_s: f64,
    /// The surface normal (`x`, `y`, `z`): the tissue pushes but never pulls
    /// along it.
    pub unilateral_axis: String,
    /// The two other axes: `tissue` (the same tissue, bilateral: the paper's
    /// study, the default) or `free` (no tissue force: the tool slides on
    /// the surface).
    #[serde(default = "default_tangential")]
    pub tangential: String,
}

/// The controller and its model of the tissue.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Controller {
    /// Law name (`kb-dob`, `paper`, `paper-eq11`, `elastic`, `pi`).
    pub law: String,
    /// γ̂, N/m.
    pub gamma_n_per_m: f64,
    /// β̂, N·s/m.
    pub beta_n_s_per_m: f64,
    /// α̂, s.
    pub alpha_s: f64,
    /// a1.
    pub a1: f64,
    /// a2.
    pub a2: f64,
    /// kb-dob: bandwidth of the force estimate, rad/s.
    pub observer_bandwidth_rad_s: f64,
    /// kb-dob: bandwidth of the model-error estimate, rad/s (≤ the above).
    pub disturbance_bandwidth_rad_s: f64,
    /// Force guard limit, N.
    pub force_limit_n: f64,
    /// kb-dob's gains when the heart motion is estimated online
    /// (`[controller.estimated_heart]`; absent: `a1`, `a2` in every case).
    /// See [`Scenario::for_estimated_heart`].
    #[serde(default)]
    pub estimated_heart: Option<EstimatedHeartGains>,
}

/// The force loop's gains for an estimated heart motion.
///
/// With the heart motion known (the simulator's truth), the force sensor's
/// noise is what the loop must not amplify, and the paper's soft gains are
/// best. With an online estimate the feed-forward carries the estimator's
/// error (about 10 mm/s of velocity on the in vivo recording, 0.3 N through
/// the tissue's damping) and, until the estimator has converged, no heart
/// motion at all: the heart is then a disturbance that only the feedback
/// rejects, and a stiffer loop is better.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EstimatedHeartGains {
    /// a1.
    pub a1: f64,
    /// a2.
    pub a2: f64,
}

/// The force sensor (ATI Mini40 class).
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sensor {
    /// `none`, `uniform` (white, in ±noise_n) or `gaussian` (std noise_n).
    pub noise: String,
    /// Noise amplitude, N.
    pub noise_n: f64,
    /// Constant bias per axis, N.
    pub bias_n: [f64; 3],
    /// Quantisation step, N (0: none).
    pub resolution_n: f64,
}

/// Robot and contact geometry.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Robot {
    /// ±1 per base axis: the direction that pushes into the tissue.
    pub into_tissue: [f64; 3],
    /// Scale of every link mass and inertia in the controller's robot model
    /// (1: the controller knows the robot exactly).
    pub model_mass_scale: f64,
    /// Whether the controller compensates joint friction with its model.
    pub compensate_friction: bool,
}

/// Metric windows.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Metrics {
    /// Phase 2 window [start, end), s.
    pub phase2_s: [f64; 2],
    /// Phase 3 window [start, end), s.
    pub phase3_s: [f64; 2],
    /// Time left out after each command edge in phase 3, s.
    pub settle_s: f64,
}

/// A scenario that cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ScenarioError {
    /// Neither a bundled name nor a readable file.
    #[error("{file}: cannot read ({message}; not a bundled scenario either: {bundled})")]
    Read {
        /// The name or path given.
        file: String,
        /// What the file system said.
        message: String,
        /// The bundled names.
        bundled: String,
    },
    /// Not TOML, a missing or unknown key, a wrong type.
    #[error("{file}: {message}")]
    Parse {
        /// The file.
        file: String,
        /// What the TOML parser said, on one line.
        message: String,
    },
    /// The console script cannot be used.
    #[error("{0}")]
    Script(String),
    /// A value out of range.
    #[error("{file}: {key} = {value} is out of range {range}")]
    Range {
        /// The file.
        file: String,
        /// The key, dotted.
        key: String,
        /// The value.
        value: String,
        /// Allowed range.
        range: String,
    },
}

impl Scenario {
    /// Parses and validates `text`; `file` names it in errors.
    pub fn from_toml(text: &str, file: &str) -> Result<Self, ScenarioError> {
        let s: Scenario = toml::from_str(text).map_err(|e| ScenarioError::Parse {
            file: file.to_owned(),
            message: e
                .to_string()
                .split_whitespace()
                .collect::<Vec<_>>()
                .join(" "),
        })?;
        s.validate(file)?;
        Ok(s)
    }

    /// Checks every value's range.
    pub fn validate(&self, file: &str) -> Result<(), ScenarioError> {
        let err = |key: &str, value: String, range: &str| ScenarioError::Range {
            file: file.to_owned(),
            key: key.to_owned(),
            value,
            range: range.to_owned(),
        };
        let within = |key: &str, v: f64, lo: f64, hi: f64, range: &str| {
            if v.is_finite() && v >= lo && v <= hi {
                Ok(())
            } else {
                Err(err(key, v.to_string(), range))
            }
        };
        let positive = |key: &str, v: f64, hi: f64, range: &str| {
            if v.is_finite() && v > 0.0 && v <= hi {
                Ok(())
            } else {
                Err(err(key, v.to_string(), range))
            }
        };
        positive("duration_s", self.duration_s, 3600.0, "(0, 3600]")?;
        within(
            "control_period_s",
            self.control_period_s,
            1e-5,
            0.01,
            "[1e-5, 0.01]",
        )?;
        if !(1..=100).contains(&self.plant_substeps) {
            return Err(err(
                "plant_substeps",
                self.plant_substeps.to_string(),
                "[1, 100]",
            ));
        }
        let c = &self.command;
        within(
            "command.step_time_s",
            c.step_time_s,
            0.0,
            self.duration_s,
            "[0, duration_s]",
        )?;
        for (i, f) in c.force_n.iter().enumerate() {
            within(&format!("command.force_n[{i}]"), *f, 0.0, 20.0, "[0, 20]")?;
        }
        within(
            "command.pulse_amplitude_n",
            c.pulse_amplitude_n,
            0.0,
            20.0,
            "[0, 20]",
        )?;
        within(
            "command.pulse_start_s",
            c.pulse_start_s,
            0.0,
            f64::MAX,
            "[0, inf)",
        )?;
        within(
            "command.pulse_period_s",
            c.pulse_period_s,
            MIN_PULSE_PERIOD_S,
            3600.0,
            "[0.01, 3600]",
        )?;
        positive(
            "command.pulse_width_s",
            c.pulse_width_s,
            c.pulse_period_s,
            "(0, pulse_period_s]",
        )?;
        let h = &self.heart;
        within("heart.start_s", h.start_s, 0.0, f64::MAX, "[0, inf)")?;
        within("heart.onset_s", h.onset_s, 0.0, 10.0, "[0, 10]")?;
        if h.source.trim().is_empty() {
            return Err(err(
                "heart.source",
                "\"\"".into(),
                "none | synthetic | a recording path",
            ));
        }
        let t = &self.tissue;
        positive("tissue.gamma_n_per_m", t.gamma_n_per_m, 1e5, "(0, 1e5]")?;
        positive("tissue.beta_n_s_per_m", t.beta_n_s_per_m, 1e4, "(0, 1e4]")?;
        positive("tissue.alpha_s", t.alpha_s, 100.0, "(0, 100]")?;
        if axis_index(&t.unilateral_axis).is_none() {
            return Err(err(
                "tissue.unilateral_axis",
                format!("{:?}", t.unilateral_axis),
                "x | y | z",
            ));
        }
        if !["tissue", "free"].contains(&t.tangential.as_str()) {
            return Err(err(
                "tissue.tangential",
                format!("{:?}", t.tangential),
                "tissue | free",
            ));
        }
        if let Some(c) = &self.console {
            within(
                "console.surface_gap_m",
                c.surface_gap_m,
                0.0,
                0.1,
                "[0, 0.1]",
            )?;
            within("console.settle_s", c.settle_s, 0.0, 10.0, "[0, 10]")?;
            if c.script.trim().is_empty() {
                return Err(err("console.script", "\"\"".into(), "a script path"));
            }
        }
        let k = &self.controller;
        if LawKind::from_name(&k.law).is_none() {
            return Err(err(
                "controller.law",
                format!("{:?}", k.law),
                "kb-dob | paper | paper-eq11 | elastic | pi",
            ));
        }
        positive("controller.gamma_n_per_m", k.gamma_n_per_m, 1e5, "(0, 1e5]")?;
        positive(
            "controller.beta_n_s_per_m",
            k.beta_n_s_per_m,
            1e4,
            "(0, 1e4]",
        )?;
        positive("controller.alpha_s", k.alpha_s, 100.0, "(0, 100]")?;
        positive("controller.a1", k.a1, 1e6, "(0, 1e6]")?;
        positive("controller.a2", k.a2, 1e4, "(0, 1e4]")?;
        positive(
            "controller.observer_bandwidth_rad_s",
            k.observer_bandwidth_rad_s,
            1e4,
            "(0, 1e4]",
        )?;
        positive(
            "controller.disturbance_bandwidth_rad_s",
            k.disturbance_bandwidth_rad_s,
            k.observer_bandwidth_rad_s,
            "(0, observer_bandwidth_rad_s]",
        )?;
        positive("controller.force_limit_n", k.force_limit_n, 50.0, "(0, 50]")?;
        if let Some(g) = &k.estimated_heart {
            positive("controller.estimated_heart.a1", g.a1, 1e6, "(0, 1e6]")?;
            positive("controller.estimated_heart.a2", g.a2, 1e4, "(0, 1e4]")?;
        }
        let s = &self.sensor;
        if !["none", "uniform", "gaussian"].contains(&s.noise.as_str()) {
            return Err(err(
                "sensor.noise",
                format!("{:?}", s.noise),
                "none | uniform | gaussian",
            ));
        }
        within("sensor.noise_n", s.noise_n, 0.0, 10.0, "[0, 10]")?;
        for (i, b) in s.bias_n.iter().enumerate() {
            within(&format!("sensor.bias_n[{i}]"), *b, -5.0, 5.0, "[-5, 5]")?;
        }
        within("sensor.resolution_n", s.resolution_n, 0.0, 1.0, "[0, 1]")?;
        let r = &self.robot;
        for (i, v) in r.into_tissue.iter().enumerate() {
            if *v != 1.0 && *v != -1.0 {
                return Err(err(
                    &format!("robot.into_tissue[{i}]"),
                    v.to_string(),
                    "-1 | 1",
                ));
            }
        }
        within(
            "robot.model_mass_scale",
            r.model_mass_scale,
            0.5,
            2.0,
            "[0.5, 2]",
        )?;
        let m = &self.metrics;
        for (key, w) in [
            ("metrics.phase2_s", m.phase2_s),
            ("metrics.phase3_s", m.phase3_s),
        ] {
            if !(w[0].is_finite() && w[1].is_finite() && 0.0 <= w[0] && w[0] < w[1]) {
                return Err(err(
                    key,
                    format!("{w:?}"),
                    "[start, end) with 0 <= start < end",
                ));
            }
        }
        within("metrics.settle_s", m.settle_s, 0.0, 10.0, "[0, 10]")?;
        Ok(())
    }

    /// The true tissue.
    pub fn tissue_params(&self) -> KelvinBoltzmannParams {
        KelvinBoltzmannParams::new(
            self.tissue.gamma_n_per_m,
            self.tissue.beta_n_s_per_m,
            self.tissue.alpha_s,
        )
    }

    /// The controller's model.
    pub fn model_params(&self) -> KelvinBoltzmannParams {
        KelvinBoltzmannParams::new(
            self.controller.gamma_n_per_m,
            self.controller.beta_n_s_per_m,
            self.controller.alpha_s,
        )
    }

    /// The law, validated at parse time.
    pub fn law(&self) -> LawKind {
        LawKind::from_name(&self.controller.law).unwrap_or(LawKind::SHIPPED)
    }

    /// The scenario as a controller fed with an online estimate of the
    /// heart motion runs it: for kb-dob, the gains of
    /// `[controller.estimated_heart]` if the scenario has that table
    /// ([`EstimatedHeartGains`]); otherwise unchanged. The paper's laws and
    /// the baselines keep their gains: they are compared as published. The
    /// simulator (`--heart-estimated`) and the force-controller process (an
    /// estimate feed) both take their controller from this.
    pub fn for_estimated_heart(&self) -> Scenario {
        let mut s = self.clone();
        if let (LawKind::KbDob, Some(g)) = (self.law(), self.controller.estimated_heart) {
            s.controller.a1 = g.a1;
            s.controller.a2 = g.a2;
        }
        s
    }

    /// Desired force per axis at `t_s`, N.
    pub fn force_desired_n(&self, t_s: f64) -> [f64; 3] {
        let c = &self.command;
        let step = if t_s >= c.step_time_s { 1.0 } else { 0.0 };
        let pulse = if c.pulse_amplitude_n > 0.0 && t_s >= c.pulse_start_s {
            let phase = (t_s - c.pulse_start_s) % c.pulse_period_s;
            if phase < c.pulse_width_s {
                c.pulse_amplitude_n
            } else {
                0.0
            }
        } else {
            0.0
        };
        c.force_n.map(|f| step * f + pulse)
    }

    /// Every instant the command jumps, s.
    pub fn command_edges_s(&self) -> Vec<f64> {
        let c = &self.command;
        let mut edges = vec![c.step_time_s];
        if c.pulse_amplitude_n > 0.0 {
            let mut start = c.pulse_start_s;
            while start < self.duration_s {
                edges.push(start);
                if start + c.pulse_width_s < self.duration_s {
                    edges.push(start + c.pulse_width_s);
                }
                start += c.pulse_period_s;
            }
        }
        edges
    }
}

/// `x` → 0, `y` → 1, `z` → 2.
pub fn axis_index(name: &str) -> Option<usize> {
    match name {
        "x" => Some(0),
        "y" => Some(1),
        "z" => Some(2),
        _ => None,
    }
}

/// The scenarios shipped in `config/scenarios/`, compiled in so that
/// `--scenario NAME` works from any directory.
pub const BUNDLED: &[(&str, &str)] = &[
    (
        "paper-fig6",
        include_str!("../../../config/scenarios/paper-fig6.toml"),
    ),
    (
        "paper-fig7",
        include_str!("../../../config/scenarios/paper-fig7.toml"),
    ),
    (
        "console-contact",
        include_str!("../../../config/scenarios/console-contact.toml"),
    ),
];

impl Scenario {
    /// A bundled scenario by `name_or_path`, else the TOML file at that path
    /// (the one explicit file read of this crate).
    pub fn load(name_or_path: &str) -> Result<Self, ScenarioError> {
        if let Some(s) = Self::bundled(name_or_path) {
            return s;
        }
        let text = std::fs::read_to_string(name_or_path).map_err(|e| ScenarioError::Read {
            file: name_or_path.to_owned(),
            message: e.to_string(),
            bundled: BUNDLED
                .iter()
                .map(|(n, _)| *n)
                .collect::<Vec<_>>()
                .join(", "),
        })?;
        Self::from_toml(&text, name_or_path)?.with_console_script()
    }

    /// Reads the `[console]` script (bundled or a file) into
    /// `console_script` and checks that it parses.
    pub fn with_console_script(mut self) -> Result<Self, ScenarioError> {
        if let Some(c) = &self.console {
            let text = crate::console::Timeline::load_text(&c.script)
                .map_err(|e| ScenarioError::Script(e.to_string()))?;
            crate::console::Timeline::from_toml(&text, &c.script, [0.0; 3])
                .map_err(|e| ScenarioError::Script(e.to_string()))?;
            self.console_script = Some(text);
        }
        Ok(self)
    }

    /// A bundled scenario by name.
    pub fn bundled(name: &str) -> Option<Result<Self, ScenarioError>> {
        BUNDLED.iter().find(|(n, _)| *n == name).map(|(n, text)| {
            Self::from_toml(text, &format!("config/scenarios/{n}.toml"))?.with_console_script()
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bundled_scenarios_parse_and_name_themselves() {
        for (name, _) in BUNDLED {
            let s = Scenario::bundled(name).unwrap().unwrap();
            assert_eq!(&s.name, name);
        }
    }

    #[test]
    fn a_pulse_period_far_below_the_control_rate_is_refused_not_a_hang() {
        // Found by fuzz/fuzz_targets/scenario_toml.rs: `command_edges_s` (the
        // simulator's metrics windows) looped ~1e291 times for this file.
        let text = BUNDLED[1]
            .1
            .replacen("pulse_period_s = 2.0", "pulse_period_s = 1e-9", 1)
            .replacen("pulse_width_s = 1.0", "pulse_width_s = 1e-10", 1);
        let e = Scenario::from_toml(&text, "s.toml")
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            "s.toml: command.pulse_period_s = 0.000000001 is out of range [0.01, 3600]"
        );
        let fast = text
            .replacen("pulse_period_s = 1e-9", "pulse_period_s = 0.01", 1)
            .replacen("duration_s = 15.0", "duration_s = 3600.0", 1);
        let s = Scenario::from_toml(&fast, "s.toml").unwrap();
        assert!(s.command_edges_s().len() <= 2 * 360_000 + 1);
    }

    #[test]
    fn the_command_has_the_paper_shape() {
        let s = Scenario::bundled("paper-fig6").unwrap().unwrap();
        assert_eq!(s.force_desired_n(0.5), [0.0; 3]);
        assert_eq!(s.force_desired_n(2.0), [4.0; 3]);
        assert_eq!(s.force_desired_n(6.7), [8.0; 3]);
        assert_eq!(s.force_desired_n(7.7), [4.0; 3]);
        let edges = s.command_edges_s();
        assert_eq!(edges.len(), 1 + 9, "{edges:?}");
        assert!((edges[9] - 14.5).abs() < 1e-12);
    }

    #[test]
    fn errors_name_the_file_the_key_and_the_range() {
        let text = include_str!("../../../config/scenarios/paper-fig6.toml");
        let cases = [
            (
                "alpha_s = 0.0567\nunilateral",
                "alpha_s = -1.0\nunilateral",
                "f.toml: tissue.alpha_s = -1 is out of range (0, 100]",
            ),
            (
                "law = \"kb-dob\"",
                "law = \"magic\"",
                "f.toml: controller.law = \"magic\" is out of range kb-dob | paper",
            ),
            ("seed = 1", "seed = 1\nsurprise = 2", "f.toml: "),
            (
                "noise = \"none\"",
                "noise = \"loud\"",
                "f.toml: sensor.noise = \"loud\" is out of range none | uniform | gaussian",
            ),
            (
                "plant_substeps = 4",
                "plant_substeps = 0",
                "f.toml: plant_substeps = 0 is out of range [1, 100]",
            ),
        ];
        for (from, to, want) in cases {
            assert!(text.contains(from), "{from}");
            let err = Scenario::from_toml(&text.replacen(from, to, 1), "f.toml")
                .unwrap_err()
                .to_string();
            assert!(err.starts_with(want), "{err}");
            assert!(!err.contains('\n'), "{err}");
        }
        let err = Scenario::from_toml(
            &text.replacen("seed = 1", "seed = 1\nsurprise = 2", 1),
            "f.toml",
        )
        .unwrap_err();
        assert!(err.to_string().contains("surprise"), "{err}");
    }

    #[test]
    fn bad_estimated_heart_gains_name_their_key() {
        let text = include_str!("../../../config/scenarios/paper-fig7.toml");
        let from = "[controller.estimated_heart]\na1 = 90.0";
        assert!(text.contains(from));
        for (to, want) in [
            (
                "[controller.estimated_heart]\na1 = -3.0",
                "f.toml: controller.estimated_heart.a1 = -3 is out of range (0, 1e6]",
            ),
            ("[controller.estimated_heart]\na1 = 90.0\na3 = 1.0", "a3"),
        ] {
            let err = Scenario::from_toml(&text.replacen(from, to, 1), "f.toml")
                .unwrap_err()
                .to_string();
            assert!(err.starts_with("f.toml: ") && err.contains(want), "{err}");
            assert!(!err.contains('\n'), "{err}");
        }
    }

    #[test]
    fn an_estimated_heart_changes_only_kb_dobs_gains() {
        let sc = Scenario::load("paper-fig7").unwrap();
        assert_eq!((sc.controller.a1, sc.controller.a2), (30.0, 1.0));
        let est = sc.for_estimated_heart();
        assert_eq!((est.controller.a1, est.controller.a2), (90.0, 5.0));
        let mut rest = est.clone();
        (rest.controller.a1, rest.controller.a2) = (30.0, 1.0);
        assert_eq!(rest, sc, "nothing else changes");
        for law in ["paper", "paper-eq11", "elastic", "pi"] {
            let mut other = sc.clone();
            other.controller.law = law.to_owned();
            assert_eq!(other.for_estimated_heart(), other, "{law}");
        }
        let mut without = sc.clone();
        without.controller.estimated_heart = None;
        assert_eq!(without.for_estimated_heart(), without);
    }

    /// The estimated-heart gains are critically damped on the model and
    /// keep kb-dob stable over the ±50 % model box (the linearised closed
    /// loop, corners included) on the paper's tissue and on issue 3's other
    /// tissue (γ ×3, β ×0.4, α ×0.35).
    #[test]
    fn the_estimated_heart_gains_are_stable_over_the_model_box() {
        use beatforce_control::{ForceGains, LawSettings, analysis::worst_over_box};
        for name in ["paper-fig7"] {
            let sc = Scenario::load(name).unwrap().for_estimated_heart();
            let gains = ForceGains::new(sc.controller.a1, sc.controller.a2).unwrap();
            let alpha = sc.model_params().alpha_s;
            assert!((gains.damping_ratio(alpha) - 1.0).abs() < 1e-9, "{name}");
            let p = sc.tissue_params();
            let other = KelvinBoltzmannParams::new(
                3.0 * p.gamma_n_per_m,
                0.4 * p.beta_n_s_per_m,
                0.35 * p.alpha_s,
            );
            for tissue in [p, other] {
                let mut s = LawSettings::new(tissue);
                s.gains = gains;
                let scan = worst_over_box(LawKind::KbDob, &tissue, &s, 0.5, 11);
                assert_eq!(scan.unstable_points, 0, "{name} {scan:?}");
                assert!(scan.worst_abscissa < -1.0, "{name} {scan:?}");
            }
        }
    }
}
