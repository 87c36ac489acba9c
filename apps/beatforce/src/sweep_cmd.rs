//! `beatforce sweep`: Monte-Carlo robustness studies of a scenario over
//! tissue parameters, model mismatch, sensor noise, heart feed-forward
//! latency and heart motions, for several controllers, in parallel on every
//! core, resumable, to CSV and a heat map.
//!
//! ## Runs
//!
//! A sweep file (`config/sweeps/*.toml`) names a base scenario, a run count,
//! a seed, the controllers, and a distribution per swept parameter. Run `r`
//! is draw `k = r / C` under controller `r % C` (C controllers), so every
//! controller meets the same draws (common random numbers). Draw `k` comes
//! from ChaCha8 seeded with `seed + k`, its values drawn in a fixed order
//! whatever is swept: a run's parameters and result depend only on the file
//! and its index, never on threads or on which runs were done before.
//!
//! ## Plants
//!
//! `--plant reduced` (default) runs `beatforce_sim::reduced`: the
//! operational-space loop that exact feedback linearisation leaves, with
//! the simulator's tissue, heart profile, sensor, metrics and the same law
//! and guard code (tested against the full plant: metrics within 3 % + 2 mN
//! on paper-fig7 and its robustness variants). `--plant full` runs the D2M2's
//! joint-space dynamics, about 75 times slower.
//!
//! ## Output
//!
//! The CSV's first line names the sweep and a hash of everything that
//! determines its results (the file's settings but its run count, the
//! scenario, the robot, the heart recordings' bytes, the plant); the second
//! is the header; then one line per run, written and flushed as it finishes.
//! On a restart with the same `--out`, the runs already in the file are
//! skipped (each checked against its recomputed parameters); a file of
//! another sweep is refused. When every run is in, the rows are put in run
//! order, so the finished file is the same whatever the threads.

use anyhow::{Context, Result, anyhow, bail};
use beatforce_app::{check_range, check_range_closed, parse_toml, read_toml};
use beatforce_control::LawKind;
use beatforce_d2m2::D2m2;
use beatforce_heart::HeartSource;
use beatforce_sim::reduced::{
    ReducedSimulation, ScenarioTable, SweepRunOptions, TipInertiaMap, delay_ticks, run_full,
};
use beatforce_sim::{RunResult, Scenario, Simulation};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use plotters::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::Instant;

#[derive(clap::Args)]
pub struct Args {
    /// The sweep definition: a TOML file (see config/sweeps/).
    #[arg(long, value_name = "PATH")]
    pub config: PathBuf,
    /// Results CSV, one line per run, appended and flushed as runs finish.
    /// An existing file of the same sweep is resumed (its runs are skipped);
    /// a file of another sweep is refused.
    #[arg(long, value_name = "PATH")]
    pub out: PathBuf,
    /// Draw the heat map (one panel per controller, the file's [plot]
    /// settings) of every run in the results into this PNG.
    #[arg(long, value_name = "PATH")]
    pub plot: Option<PathBuf>,
    /// Number of runs, overriding the file's `runs` (a larger count extends
    /// a finished sweep: runs 0..N are the same whatever N).
    #[arg(long, value_name = "N")]
    pub runs: Option<usize>,
    /// Worker threads [default: every core].
    #[arg(long, value_name = "N")]
    pub threads: Option<usize>,
    /// reduced: the operational-space loop after exact feedback
    /// linearisation (fast; needs robot.model_mass_scale = 1 and friction
    /// compensated); full: the D2M2's joint-space dynamics (~75x slower).
    #[arg(long, value_enum, default_value_t = PlantKind::Reduced)]
    pub plant: PlantKind,
    /// Print exactly one JSON object (the summary) instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// Which plant a sweep runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum PlantKind {
    Reduced,
    Full,
}

impl PlantKind {
    fn name(self) -> &'static str {
        match self {
            PlantKind::Reduced => "reduced",
            PlantKind::Full => "full",
        }
    }
}

// ---------------------------------------------------------------------------
// The sweep file.

/// Most runs a sweep may ask for.
const MAX_RUNS: usize = 10_000_000;

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct SweepFile {
    name: String,
    scenario: String,
    runs: usize,
    seed: u64,
    controllers: Vec<String>,
    #[serde(default)]
    tissue: TissueDists,
    #[serde(default)]
    model: ModelDists,
    #[serde(default)]
    sensor: SensorDists,
    #[serde(default)]
    heart: HeartDists,
    #[serde(default)]
    plot: PlotSpec,
}

#[derive(Clone, Debug, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct TissueDists {
    gamma_n_per_m: Option<Dist>,
    beta_n_s_per_m: Option<Dist>,
    alpha_s: Option<Dist>,
}

#[derive(Clone, Debug, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct ModelDists {
    gamma_ratio: Option<Dist>,
    beta_ratio: Option<Dist>,
    alpha_ratio: Option<Dist>,
}

#[derive(Clone, Debug, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct SensorDists {
    noise_n: Option<Dist>,
}

#[derive(Clone, Debug, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct HeartDists {
    sources: Option<Vec<String>>,
    latency_s: Option<Dist>,
}

/// A swept parameter: uniform over `[min, max]`, or uniform in its
/// logarithm.
#[derive(Clone, Copy, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct Dist {
    min: f64,
    max: f64,
    #[serde(default)]
    scale: Scale,
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Deserialize, Serialize)]
#[serde(rename_all = "kebab-case")]
enum Scale {
    #[default]
    Linear,
    Log,
}

impl Dist {
    /// The value at quantile `u` in [0, 1).
    fn at(&self, u: f64) -> f64 {
        match self.scale {
            Scale::Linear => self.min + u * (self.max - self.min),
            Scale::Log => (self.min.ln() + u * (self.max.ln() - self.min.ln())).exp(),
        }
    }
}

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct PlotSpec {
    #[serde(default = "default_x")]
    x: Param,
    #[serde(default = "default_y")]
    y: Param,
    #[serde(default = "default_bins")]
    bins: usize,
    #[serde(default)]
    metric: Metric,
}

fn default_x() -> Param {
    Param::GammaRatio
}

fn default_y() -> Param {
    Param::BetaRatio
}

fn default_bins() -> usize {
    20
}

impl Default for PlotSpec {
    fn default() -> Self {
        Self {
            x: default_x(),
            y: default_y(),
            bins: default_bins(),
            metric: Metric::default(),
        }
    }
}

/// A swept parameter's name (CSV column, plot axis).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
enum Param {
    GammaNPerM,
    BetaNSPerM,
    AlphaS,
    GammaRatio,
    BetaRatio,
    AlphaRatio,
    NoiseN,
    LatencyS,
}

impl Param {
    fn key(self) -> &'static str {
        match self {
            Param::GammaNPerM => "tissue.gamma_n_per_m",
            Param::BetaNSPerM => "tissue.beta_n_s_per_m",
            Param::AlphaS => "tissue.alpha_s",
            Param::GammaRatio => "model.gamma_ratio",
            Param::BetaRatio => "model.beta_ratio",
            Param::AlphaRatio => "model.alpha_ratio",
            Param::NoiseN => "sensor.noise_n",
            Param::LatencyS => "heart.latency_s",
        }
    }

    fn label(self) -> &'static str {
        match self {
            Param::GammaNPerM => "tissue γ (N/m)",
            Param::BetaNSPerM => "tissue β (N·s/m)",
            Param::AlphaS => "tissue α (s)",
            Param::GammaRatio => "model γ / tissue γ",
            Param::BetaRatio => "model β / tissue β",
            Param::AlphaRatio => "model α / tissue α",
            Param::NoiseN => "sensor noise (N)",
            Param::LatencyS => "heart feed-forward latency (s)",
        }
    }
}

/// The metric a heat map shows (the largest of the three axes).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
enum Metric {
    #[default]
    Phase2RmsN,
    Phase3RmsN,
}

impl Metric {
    fn label(self) -> &'static str {
        match self {
            Metric::Phase2RmsN => "phase-2 RMS error (N)",
            Metric::Phase3RmsN => "phase-3 RMS error (N)",
        }
    }
}

/// A validated sweep: the file, its base scenario and its heart sources.
struct Sweep {
    file: SweepFile,
    shown: String,
    base: Scenario,
    laws: Vec<LawKind>,
    sources: Vec<String>,
    /// The base scenario's model / tissue ratios (the default of [model]).
    base_ratios: [f64; 3],
}

impl Sweep {
    fn parse(text: &str, shown: &str) -> Result<Self> {
        let file: SweepFile = parse_toml(text, shown)?;
        let f = &file;
        let name_ok = !f.name.is_empty()
            && f.name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || "._-".contains(c));
        if !name_ok {
            bail!(
                "{shown}: name = {:?} is out of range (letters, digits, '.', '_', '-')",
                f.name
            );
        }
        if !(1..=MAX_RUNS).contains(&f.runs) {
            bail!("{shown}: runs = {} is out of range [1, {MAX_RUNS}]", f.runs);
        }
        if f.controllers.is_empty() {
            bail!("{shown}: controllers = [] is out of range (at least one law)");
        }
        let mut laws = Vec::new();
        for (i, c) in f.controllers.iter().enumerate() {
            let Some(law) = LawKind::from_name(c) else {
                bail!(
                    "{shown}: controllers[{i}] = {c:?} is out of range kb-dob | paper | paper-eq11 | elastic | pi"
                );
            };
            if laws.contains(&law) {
                bail!("{shown}: controllers[{i}] = {c:?} is listed twice");
            }
            laws.push(law);
        }
        let dists = [
            (Param::GammaNPerM, f.tissue.gamma_n_per_m, 0.0, 1e5, false),
            (Param::BetaNSPerM, f.tissue.beta_n_s_per_m, 0.0, 1e4, false),
            (Param::AlphaS, f.tissue.alpha_s, 0.0, 100.0, false),
            (Param::GammaRatio, f.model.gamma_ratio, 0.0, 10.0, false),
            (Param::BetaRatio, f.model.beta_ratio, 0.0, 10.0, false),
            (Param::AlphaRatio, f.model.alpha_ratio, 0.0, 10.0, false),
            (Param::NoiseN, f.sensor.noise_n, 0.0, 10.0, true),
            (Param::LatencyS, f.heart.latency_s, 0.0, 1.0, true),
        ];
        for (p, d, lo, hi, zero_ok) in dists {
            let Some(d) = d else { continue };
            let key = p.key();
            for (end, v) in [("min", d.min), ("max", d.max)] {
                let key = format!("{key}.{end}");
                if zero_ok && d.scale == Scale::Linear {
                    check_range_closed(shown, &key, v, lo, hi)?;
                } else {
                    check_range(shown, &key, v, lo, hi)?;
                }
            }
            if d.min > d.max {
                bail!(
                    "{shown}: {key}.min = {} is out of range [{key}.max = {}]: min must not exceed max",
                    d.min,
                    d.max
                );
            }
        }
        let base = Scenario::load(&f.scenario).with_context(|| format!("{shown}: scenario"))?;
        if base.console.is_some() {
            bail!(
                "{shown}: scenario = {:?} is console-driven: a sweep runs force-command scenarios",
                f.scenario
            );
        }
        let sources = match &f.heart.sources {
            Some(s) if s.is_empty() => {
                bail!("{shown}: heart.sources = [] is out of range (at least one source)")
            }
            Some(s) => s.clone(),
            None => vec![base.heart.source.clone()],
        };
        for (i, s) in sources.iter().enumerate() {
            if s.is_empty() || s.starts_with('#') || s.contains([',', '"', '\n', '\r']) {
                bail!(
                    "{shown}: heart.sources[{i}] = {s:?} is out of range (a non-empty source without ',', '\"' or a line break)"
                );
            }
        }
        let plot = &f.plot;
        if !(2..=200).contains(&plot.bins) {
            bail!(
                "{shown}: plot.bins = {} is out of range [2, 200]",
                plot.bins
            );
        }
        if plot.x == plot.y {
            bail!(
                "{shown}: plot.y = {:?} is out of range (not plot.x)",
                plot.y.key()
            );
        }
        let base_ratios = [
            base.controller.gamma_n_per_m / base.tissue.gamma_n_per_m,
            base.controller.beta_n_s_per_m / base.tissue.beta_n_s_per_m,
            base.controller.alpha_s / base.tissue.alpha_s,
        ];
        let sweep = Self {
            file,
            shown: shown.to_owned(),
            base,
            laws,
            sources,
            base_ratios,
        };
        sweep.check_corners()?;
        Ok(sweep)
    }

    /// The 64 corners of the tissue × model box (each with its six values:
    /// tissue γ, β, α, model ratios).
    fn corners(&self) -> Vec<([f64; 6], Case)> {
        let ends = |d: &Option<Dist>, default: f64| match d {
            Some(d) => [d.min, d.max],
            None => [default; 2],
        };
        let f = &self.file;
        let t = &self.base.tissue;
        let axes = [
            ends(&f.tissue.gamma_n_per_m, t.gamma_n_per_m),
            ends(&f.tissue.beta_n_s_per_m, t.beta_n_s_per_m),
            ends(&f.tissue.alpha_s, t.alpha_s),
            ends(&f.model.gamma_ratio, self.base_ratios[0]),
            ends(&f.model.beta_ratio, self.base_ratios[1]),
            ends(&f.model.alpha_ratio, self.base_ratios[2]),
        ];
        (0..64usize)
            .map(|corner| {
                let v: [f64; 6] = std::array::from_fn(|i| axes[i][(corner >> i) & 1]);
                let case = Case {
                    run: 0,
                    draw: 0,
                    controller: 0,
                    heart: 0,
                    seed: 0,
                    tissue: [v[0], v[1], v[2]],
                    ratios: [v[3], v[4], v[5]],
                    noise_n: self.base.sensor.noise_n,
                    latency_ticks: 0,
                };
                (v, case)
            })
            .collect()
    }

    /// Every corner of the tissue × model box gives a scenario each law can
    /// run (ranges, observer constraints): a draw inside cannot fail.
    fn check_corners(&self) -> Result<()> {
        let robot = D2m2::default_model().context("robot model")?;
        for (v, case) in self.corners() {
            for law in &self.laws {
                let sc = self.scenario(&case, *law);
                let err = match sc.validate("") {
                    Err(e) => Some(e.to_string()),
                    Ok(()) => beatforce_sim::build_controller(&sc, &robot)
                        .err()
                        .map(|e| e.to_string()),
                };
                if let Some(e) = err {
                    bail!(
                        "{}: the corner tissue ({}, {}, {}) with model ratios ({}, {}, {}) cannot run {}: {}",
                        self.shown,
                        v[0],
                        v[1],
                        v[2],
                        v[3],
                        v[4],
                        v[5],
                        law.name(),
                        e.trim_start_matches(": ")
                    );
                }
            }
        }
        Ok(())
    }

    /// The parameters of run `run`.
    fn case(&self, run: usize) -> Case {
        let c = self.laws.len();
        let draw = run / c;
        let f = &self.file;
        let mut rng = ChaCha8Rng::seed_from_u64(f.seed.wrapping_add(draw as u64));
        // Always the same draws in the same order, swept or not.
        let mut next = |d: &Option<Dist>, default: f64| {
            let u: f64 = rng.random();
            d.map_or(default, |d| d.at(u))
        };
        let t = &self.base.tissue;
        let tissue = [
            next(&f.tissue.gamma_n_per_m, t.gamma_n_per_m),
            next(&f.tissue.beta_n_s_per_m, t.beta_n_s_per_m),
            next(&f.tissue.alpha_s, t.alpha_s),
        ];
        let ratios = [
            next(&f.model.gamma_ratio, self.base_ratios[0]),
            next(&f.model.beta_ratio, self.base_ratios[1]),
            next(&f.model.alpha_ratio, self.base_ratios[2]),
        ];
        let noise_n = next(&f.sensor.noise_n, self.base.sensor.noise_n);
        let latency_s = next(&f.heart.latency_s, 0.0);
        let heart = rng.random_range(0..self.sources.len());
        let seed: u64 = rng.random();
        Case {
            run,
            draw,
            controller: run % c,
            heart,
            seed,
            tissue,
            ratios,
            noise_n,
            latency_ticks: delay_ticks(&self.base, latency_s),
        }
    }

    /// The scenario of `case` under `law`.
    fn scenario(&self, case: &Case, law: LawKind) -> Scenario {
        let mut s = self.base.clone();
        s.controller.law = law.name().to_owned();
        (
            s.tissue.gamma_n_per_m,
            s.tissue.beta_n_s_per_m,
            s.tissue.alpha_s,
        ) = (case.tissue[0], case.tissue[1], case.tissue[2]);
        (
            s.controller.gamma_n_per_m,
            s.controller.beta_n_s_per_m,
            s.controller.alpha_s,
        ) = (
            case.tissue[0] * case.ratios[0],
            case.tissue[1] * case.ratios[1],
            case.tissue[2] * case.ratios[2],
        );
        if s.sensor.noise == "none" && case.noise_n > 0.0 {
            s.sensor.noise = "uniform".into();
        }
        s.sensor.noise_n = case.noise_n;
        s.seed = case.seed;
        s.heart.source = self.sources[case.heart].clone();
        s
    }

    /// The first line of the results file: the sweep and the hash of
    /// everything that determines its rows.
    fn signature(&self, plant: PlantKind, robot: &D2m2) -> Result<String> {
        let mut settings = self.file.clone();
        settings.runs = 0;
        settings.plot = PlotSpec::default();
        let mut h = Fnv64::new();
        h.update(b"beatforce-sweep/1\n");
        h.update(serde_json::to_string(&settings)?.as_bytes());
        h.update(format!("{:?}", self.base).as_bytes());
        h.update(format!("{robot:?}").as_bytes());
        h.update(plant.name().as_bytes());
        for s in &self.sources {
            h.update(s.as_bytes());
            if Path::new(s).is_file() {
                h.update(&std::fs::read(s).with_context(|| format!("{s}: cannot read"))?);
            }
        }
        Ok(format!(
            "# beatforce-sweep v1 name={} plant={} hash={:016x}",
            self.file.name,
            plant.name(),
            h.finish()
        ))
    }

    fn value(&self, case: &Case, p: Param) -> f64 {
        match p {
            Param::GammaNPerM => case.tissue[0],
            Param::BetaNSPerM => case.tissue[1],
            Param::AlphaS => case.tissue[2],
            Param::GammaRatio => case.ratios[0],
            Param::BetaRatio => case.ratios[1],
            Param::AlphaRatio => case.ratios[2],
            Param::NoiseN => case.noise_n,
            Param::LatencyS => case.latency_s(&self.base),
        }
    }

    /// The swept range of `p`, if it is swept.
    fn range(&self, p: Param) -> Option<(f64, f64, Scale)> {
        let f = &self.file;
        let d = match p {
            Param::GammaNPerM => f.tissue.gamma_n_per_m,
            Param::BetaNSPerM => f.tissue.beta_n_s_per_m,
            Param::AlphaS => f.tissue.alpha_s,
            Param::GammaRatio => f.model.gamma_ratio,
            Param::BetaRatio => f.model.beta_ratio,
            Param::AlphaRatio => f.model.alpha_ratio,
            Param::NoiseN => f.sensor.noise_n,
            Param::LatencyS => f.heart.latency_s,
        }?;
        (d.min < d.max).then_some((d.min, d.max, d.scale))
    }
}

/// FNV-1a, 64 bits: a stable hash of the sweep's settings (not a
/// cryptographic one: it tells sweeps apart, it does not authenticate).
struct Fnv64(u64);

impl Fnv64 {
    fn new() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }

    fn update(&mut self, bytes: &[u8]) {
        for b in bytes {
            self.0 ^= u64::from(*b);
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
        // A separator, so that ("ab", "c") and ("a", "bc") differ.
        self.0 ^= 0xff;
        self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
    }

    fn finish(&self) -> u64 {
        self.0
    }
}

/// One run's parameters.
#[derive(Clone, Debug, PartialEq)]
struct Case {
    run: usize,
    draw: usize,
    controller: usize,
    heart: usize,
    seed: u64,
    /// True tissue γ, β, α.
    tissue: [f64; 3],
    /// Model / tissue ratios.
    ratios: [f64; 3],
    noise_n: f64,
    latency_ticks: usize,
}

impl Case {
    fn latency_s(&self, base: &Scenario) -> f64 {
        self.latency_ticks as f64 * base.control_period_s
    }

    /// The parameter columns of the CSV (up to and including `latency_s`).
    fn csv_prefix(&self, sweep: &Sweep) -> String {
        format!(
            "{},{},{},{},{},{},{},{},{},{},{},{},{}",
            self.run,
            self.draw,
            sweep.laws[self.controller].name(),
            sweep.sources[self.heart],
            self.seed,
            self.tissue[0],
            self.tissue[1],
            self.tissue[2],
            self.ratios[0],
            self.ratios[1],
            self.ratios[2],
            self.noise_n,
            self.latency_s(&sweep.base),
        )
    }
}

const HEADER: &str = "run,draw,controller,heart,seed,gamma_n_per_m,beta_n_s_per_m,alpha_s,\
gamma_ratio,beta_ratio,alpha_ratio,noise_n,latency_s,status,guard_tripped_at_s,stopped_at_s,\
phase2_rms_x_n,phase2_rms_y_n,phase2_rms_z_n,phase3_rms_x_n,phase3_rms_y_n,phase3_rms_z_n,\
phase2_rms_n,phase3_rms_n,phase2_max_abs_n,peak_force_n";
const PREFIX_COLUMNS: usize = 13;
const COLUMNS: usize = 26;

/// How a run ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
enum Status {
    /// Ran to the end, the force guard never tripped.
    Ok,
    /// The force guard tripped: the law lost the force.
    Guard,
    /// The plant's state became non-finite (the run stopped early).
    Diverged,
}

impl Status {
    fn name(self) -> &'static str {
        match self {
            Status::Ok => "ok",
            Status::Guard => "guard",
            Status::Diverged => "diverged",
        }
    }

    fn from_name(s: &str) -> Option<Self> {
        [Status::Ok, Status::Guard, Status::Diverged]
            .into_iter()
            .find(|k| k.name() == s)
    }
}

/// One run's outcome.
#[derive(Clone, Debug, PartialEq)]
struct Outcome {
    status: Status,
    guard_tripped_at_s: Option<f64>,
    stopped_at_s: Option<f64>,
    phase2_rms_n: [f64; 3],
    phase3_rms_n: [f64; 3],
    phase2_max_abs_n: f64,
    peak_force_n: f64,
}

impl Outcome {
    fn from_result(r: &RunResult) -> Self {
        let phase2_rms_n = r.axes.map(|a| a.phase2_rms_n);
        let phase3_rms_n = r.axes.map(|a| a.phase3_rms_n);
        let phase2_max_abs_n = r.axes.iter().map(|a| a.phase2_max_abs_n).fold(0.0, max_nan);
        let peak_force_n = r.axes.iter().map(|a| a.peak_force_n).fold(0.0, max_nan);
        let finite = phase2_rms_n
            .iter()
            .chain(&phase3_rms_n)
            .chain([&phase2_max_abs_n, &peak_force_n])
            .all(|v| v.is_finite());
        let status = if r.stopped.is_some() || !finite {
            Status::Diverged
        } else if r.guard_tripped_at_s.is_some() {
            Status::Guard
        } else {
            Status::Ok
        };
        Self {
            status,
            guard_tripped_at_s: r.guard_tripped_at_s,
            stopped_at_s: r.stopped.as_ref().map(|(t, _)| *t),
            phase2_rms_n,
            phase3_rms_n,
            phase2_max_abs_n,
            peak_force_n,
        }
    }

    fn phase2(&self) -> f64 {
        self.phase2_rms_n.iter().copied().fold(0.0, max_nan)
    }

    fn phase3(&self) -> f64 {
        self.phase3_rms_n.iter().copied().fold(0.0, max_nan)
    }

    fn metric(&self, m: Metric) -> f64 {
        match m {
            Metric::Phase2RmsN => self.phase2(),
            Metric::Phase3RmsN => self.phase3(),
        }
    }

    /// The metric columns of the CSV (from `status`).
    fn csv_suffix(&self) -> String {
        let opt = |v: Option<f64>| v.map(|v| v.to_string()).unwrap_or_default();
        let [a, b, c] = self.phase2_rms_n;
        let [d, e, f] = self.phase3_rms_n;
        format!(
            "{},{},{},{a},{b},{c},{d},{e},{f},{},{},{},{}",
            self.status.name(),
            opt(self.guard_tripped_at_s),
            opt(self.stopped_at_s),
            self.phase2(),
            self.phase3(),
            self.phase2_max_abs_n,
            self.peak_force_n,
        )
    }

    /// Parses the metric columns (`fields` from `status` on).
    fn parse(fields: &[&str]) -> Option<Self> {
        let num = |s: &str| s.parse::<f64>().ok();
        let opt = |s: &str| {
            if s.is_empty() {
                Some(None)
            } else {
                num(s).map(Some)
            }
        };
        if fields.len() != COLUMNS - PREFIX_COLUMNS {
            return None;
        }
        Some(Self {
            status: Status::from_name(fields[0])?,
            guard_tripped_at_s: opt(fields[1])?,
            stopped_at_s: opt(fields[2])?,
            phase2_rms_n: [num(fields[3])?, num(fields[4])?, num(fields[5])?],
            phase3_rms_n: [num(fields[6])?, num(fields[7])?, num(fields[8])?],
            phase2_max_abs_n: num(fields[11])?,
            peak_force_n: num(fields[12])?,
        })
    }
}

/// The larger, NaN winning (a NaN metric must not hide).
fn max_nan(a: f64, b: f64) -> f64 {
    if a.is_nan() || b.is_nan() {
        f64::NAN
    } else {
        a.max(b)
    }
}

// ---------------------------------------------------------------------------
// Running.

/// What every run shares: the robot, the heart motions, and for the reduced
/// plant the heart tables and the tip inertia map.
struct Shared {
    robot: D2m2,
    hearts: Vec<HeartSource>,
    tables: Vec<ScenarioTable>,
    inertia: Option<Arc<TipInertiaMap>>,
}

impl Shared {
    fn new(sweep: &Sweep, plant: PlantKind) -> Result<Self> {
        let robot = D2m2::default_model().context("robot model")?;
        let hearts = sweep
            .sources
            .iter()
            .map(|s| {
                HeartSource::load(s, sweep.base.seed)
                    .with_context(|| format!("{}: heart.sources", sweep.shown))
            })
            .collect::<Result<Vec<_>>>()?;
        let (tables, inertia) = match plant {
            PlantKind::Reduced => {
                let map = Arc::new(
                    TipInertiaMap::for_scenario(&sweep.base, &robot)
                        .context("the reduced plant's tip inertia map")?,
                );
                // The integration steps the stiffest, fastest corner needs
                // (the base scenario first: it must suit the plant at all).
                let mut steps_per_tick = 1;
                let corners = sweep.corners();
                let scenarios = std::iter::once(sweep.base.clone()).chain(
                    corners
                        .iter()
                        .map(|(_, case)| sweep.scenario(case, sweep.laws[0])),
                );
                for sc in scenarios {
                    let sim = ReducedSimulation::new(&sc, &robot, map.clone())
                        .map_err(|e| anyhow!("--plant reduced: {e} (--plant full)"))?;
                    steps_per_tick = steps_per_tick.max(sim.steps_per_tick());
                }
                let tables = hearts
                    .iter()
                    .map(|h| ScenarioTable::new(&sweep.base, h.truth(), steps_per_tick))
                    .collect();
                (tables, Some(map))
            }
            PlantKind::Full => (Vec::new(), None),
        };
        Ok(Self {
            robot,
            hearts,
            tables,
            inertia,
        })
    }

    fn run(&self, sweep: &Sweep, case: &Case) -> Result<Outcome> {
        let law = sweep.laws[case.controller];
        let sc = sweep.scenario(case, law);
        sc.validate(&format!("run {}", case.run))?;
        let opts = SweepRunOptions {
            trace_every: 0,
            heart_delay_ticks: case.latency_ticks,
        };
        let result = match &self.inertia {
            Some(map) => ReducedSimulation::new(&sc, &self.robot, map.clone())
                .and_then(|sim| sim.run(&self.tables[case.heart], &opts))
                .with_context(|| format!("run {}", case.run))?,
            None => {
                let sim = Simulation::new(&sc, &self.robot)
                    .with_context(|| format!("run {}", case.run))?;
                run_full(&sim, self.hearts[case.heart].truth(), &opts)
                    .with_context(|| format!("run {}", case.run))?
            }
        };
        Ok(Outcome::from_result(&result))
    }
}

/// The rows of an existing results file: their run indices and lines.
struct Existing {
    rows: BTreeMap<usize, (String, Outcome)>,
    /// Whether the rows are in run order in the file.
    sorted: bool,
    /// Bytes of complete lines (an incomplete last line is cut off).
    complete_len: u64,
    /// Whether an incomplete last line was found.
    cut: bool,
}

/// Reads `out` if it exists: checks it is this sweep's (first line, header,
/// every row's parameters).
fn read_existing(out: &Path, signature: &str, sweep: &Sweep) -> Result<Option<Existing>> {
    let shown = out.display();
    let bytes = match std::fs::read(out) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(e).with_context(|| format!("{shown}: cannot read")),
    };
    if bytes.is_empty() {
        return Ok(None);
    }
    let complete_len = bytes.iter().rposition(|b| *b == b'\n').map_or(0, |i| i + 1);
    let text = std::str::from_utf8(&bytes[..complete_len])
        .map_err(|_| anyhow!("{shown}: not a beatforce sweep results file (not UTF-8 text)"))?;
    let mut lines = text.lines();
    let first = lines.next().unwrap_or("");
    if first != signature {
        let other = if first.starts_with("# beatforce-sweep ") {
            format!("the results of another sweep or plant ({first})")
        } else {
            "not a beatforce sweep results file".to_owned()
        };
        bail!(
            "{shown}: {other}; this sweep is `{signature}`: give another --out, or delete the file to start over"
        );
    }
    match lines.next() {
        Some(h) if h == HEADER => {}
        None => {}
        Some(_) => bail!("{shown}: line 2 is not the sweep's CSV header (corrupted file)"),
    }
    let mut rows = BTreeMap::new();
    let mut sorted = true;
    let mut last = None;
    for (i, line) in lines.enumerate() {
        let n = i + 3;
        let fields: Vec<&str> = line.split(',').collect();
        let corrupted = || anyhow!("{shown}: line {n} is not a row of this sweep (corrupted file)");
        if fields.len() != COLUMNS {
            return Err(corrupted());
        }
        let run: usize = fields[0].parse().map_err(|_| corrupted())?;
        if run >= MAX_RUNS {
            return Err(corrupted());
        }
        let prefix = sweep.case(run).csv_prefix(sweep);
        if fields[..PREFIX_COLUMNS].join(",") != prefix {
            bail!(
                "{shown}: line {n}: run {run}'s parameters are not this sweep's (corrupted or edited file)"
            );
        }
        let outcome = Outcome::parse(&fields[PREFIX_COLUMNS..]).ok_or_else(corrupted)?;
        if rows.insert(run, (line.to_owned(), outcome)).is_some() {
            bail!("{shown}: line {n}: run {run} appears twice (corrupted file)");
        }
        if last.is_some_and(|l| l > run) {
            sorted = false;
        }
        last = Some(run);
    }
    Ok(Some(Existing {
        rows,
        sorted,
        complete_len: complete_len as u64,
        cut: complete_len < bytes.len(),
    }))
}

/// What a sweep did.
struct Report {
    runs: usize,
    done: usize,
    skipped: usize,
    elapsed_s: f64,
    threads: usize,
}

pub fn run(args: Args) -> Result<()> {
    let started = Instant::now();
    let mut sweep = read_toml(&args.config, Sweep::parse)?;
    if let Some(n) = args.runs {
        if !(1..=MAX_RUNS).contains(&n) {
            bail!("--runs {n}: out of range [1, {MAX_RUNS}]");
        }
        sweep.file.runs = n;
    }
    let threads = match args.threads {
        Some(n) if !(1..=1024).contains(&n) => bail!("--threads {n}: out of range [1, 1024]"),
        Some(n) => n,
        None => std::thread::available_parallelism().map_or(1, |n| n.get()),
    };
    if args.plot.is_some() {
        for (key, p) in [("plot.x", sweep.file.plot.x), ("plot.y", sweep.file.plot.y)] {
            if sweep.range(p).is_none() {
                bail!(
                    "{}: {key} = {:?} is out of range (a swept key with min < max) for --plot",
                    sweep.shown,
                    p.key()
                );
            }
        }
    }
    let shared = Shared::new(&sweep, args.plant)?;
    let signature = sweep.signature(args.plant, &shared.robot)?;
    let out = &args.out;
    let shown = out.display().to_string();
    let existing = read_existing(out, &signature, &sweep)?;
    let runs = sweep.file.runs;

    // Open for appending (a new file gets the two header lines).
    let mut file = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(out)
        .with_context(|| format!("{shown}: cannot open for writing"))?;
    let mut rows: BTreeMap<usize, (String, Outcome)> = BTreeMap::new();
    let mut sorted = true;
    match existing {
        Some(e) => {
            if e.cut {
                file.set_len(e.complete_len)
                    .with_context(|| format!("{shown}: cannot cut the incomplete last line"))?;
                if !args.json {
                    eprintln!("{shown}: dropped an incomplete last line (an interrupted run)");
                }
            }
            if e.complete_len < (signature.len() + HEADER.len() + 2) as u64 {
                // Only the first line: add the header.
                writeln!(file, "{HEADER}").with_context(|| format!("{shown}: cannot write"))?;
            }
            rows = e.rows;
            sorted = e.sorted;
        }
        None => {
            file.set_len(0)
                .with_context(|| format!("{shown}: cannot write"))?;
            file.write_all(format!("{signature}\n{HEADER}\n").as_bytes())
                .with_context(|| format!("{shown}: cannot write"))?;
        }
    }
    let pending: Vec<usize> = (0..runs).filter(|r| !rows.contains_key(r)).collect();
    let skipped = runs - pending.len();

    let progress = if std::io::stderr().is_terminal() && !pending.is_empty() {
        ProgressBar::with_draw_target(Some(pending.len() as u64), ProgressDrawTarget::stderr())
    } else {
        ProgressBar::hidden()
    };
    progress.set_style(
        ProgressStyle::with_template(
            "{elapsed_precise} [{wide_bar}] {pos}/{len} runs · {per_sec} · eta {eta}",
        )
        .map_err(|e| anyhow!("progress bar: {e}"))?,
    );
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .context("cannot start the worker threads")?;
    let writer = Mutex::new((file, Vec::<(usize, String, Outcome)>::new()));
    pool.install(|| {
        pending.par_iter().try_for_each(|&r| -> Result<()> {
            let case = sweep.case(r);
            let outcome = shared.run(&sweep, &case)?;
            let line = format!("{},{}", case.csv_prefix(&sweep), outcome.csv_suffix());
            let mut guard = writer.lock().unwrap_or_else(|e| e.into_inner());
            // One write per line on an unbuffered file: on disk as it ends.
            guard
                .0
                .write_all(format!("{line}\n").as_bytes())
                .with_context(|| format!("{shown}: cannot write"))?;
            guard.1.push((r, line, outcome));
            drop(guard);
            progress.inc(1);
            Ok(())
        })
    })?;
    progress.finish_and_clear();
    let (file, new_rows) = writer.into_inner().unwrap_or_else(|e| e.into_inner());
    drop(file);
    let done = new_rows.len();
    if done > 0 {
        sorted = false;
    }
    for (r, line, outcome) in new_rows {
        rows.insert(r, (line, outcome));
    }

    // Every run in: put the rows in run order (atomically).
    if (0..runs).all(|r| rows.contains_key(&r)) && !sorted {
        let tmp = out.with_extension("csv.sorting");
        let mut text = format!("{signature}\n{HEADER}\n");
        for (line, _) in rows.values() {
            text.push_str(line);
            text.push('\n');
        }
        std::fs::write(&tmp, text).with_context(|| format!("{}: cannot write", tmp.display()))?;
        std::fs::rename(&tmp, out).with_context(|| format!("{shown}: cannot replace"))?;
    }

    let results: Vec<(Case, Outcome)> = rows
        .range(..runs)
        .map(|(r, (_, o))| (sweep.case(*r), o.clone()))
        .collect();
    if let Some(path) = &args.plot {
        draw_heatmap(path, &sweep, args.plant, &results)?;
    }
    let report = Report {
        runs,
        done,
        skipped,
        elapsed_s: started.elapsed().as_secs_f64(),
        threads,
    };
    let summary = summarise(&sweep, &results);
    if args.json {
        let json = serde_json::json!({
            "sweep": sweep.file.name,
            "config": args.config.display().to_string(),
            "out": shown,
            "plot": args.plot.as_ref().map(|p| p.display().to_string()),
            "plant": args.plant.name(),
            "runs": report.runs,
            "done": report.done,
            "skipped": report.skipped,
            "elapsed_s": report.elapsed_s,
            "threads": report.threads,
            "controllers": summary.iter().map(|s| (s.law.to_owned(), s.to_json(&sweep))).collect::<serde_json::Map<_, _>>(),
        });
        println!("{}", serde_json::to_string_pretty(&json)?);
    } else {
        print_table(&sweep, args.plant, &report, &summary, &shown);
    }
    Ok(())
}

// ---------------------------------------------------------------------------
// Summary.

struct ControllerSummary<'a> {
    law: &'static str,
    runs: usize,
    ok: usize,
    guard: usize,
    diverged: usize,
    phase2: Option<Quantiles>,
    phase3: Option<Quantiles>,
    peak_force_n: Option<f64>,
    worst: Option<&'a (Case, Outcome)>,
}

#[derive(Clone, Copy, Debug, PartialEq)]
struct Quantiles {
    p50: f64,
    p90: f64,
    p99: f64,
    max: f64,
}

impl Quantiles {
    /// Nearest-rank quantiles of `v` (`None` when empty).
    fn of(mut v: Vec<f64>) -> Option<Self> {
        if v.is_empty() {
            return None;
        }
        v.sort_by(f64::total_cmp);
        let q = |p: f64| v[((p * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1];
        Some(Self {
            p50: q(0.5),
            p90: q(0.9),
            p99: q(0.99),
            max: v[v.len() - 1],
        })
    }

    fn to_json(self) -> serde_json::Value {
        serde_json::json!({"p50": self.p50, "p90": self.p90, "p99": self.p99, "max": self.max})
    }
}

fn summarise<'a>(sweep: &Sweep, results: &'a [(Case, Outcome)]) -> Vec<ControllerSummary<'a>> {
    sweep
        .laws
        .iter()
        .enumerate()
        .map(|(c, law)| {
            let mine: Vec<&(Case, Outcome)> =
                results.iter().filter(|(k, _)| k.controller == c).collect();
            let ok: Vec<&Outcome> = mine
                .iter()
                .map(|(_, o)| o)
                .filter(|o| o.status == Status::Ok)
                .collect();
            let count = |s: Status| mine.iter().filter(|(_, o)| o.status == s).count();
            // The worst run: the most severe ending, then the largest
            // phase-2 error.
            let worst = mine.iter().copied().max_by(|a, b| {
                a.1.status
                    .cmp(&b.1.status)
                    .then(a.1.phase2().total_cmp(&b.1.phase2()))
            });
            ControllerSummary {
                law: law.name(),
                runs: mine.len(),
                ok: ok.len(),
                guard: count(Status::Guard),
                diverged: count(Status::Diverged),
                phase2: Quantiles::of(ok.iter().map(|o| o.phase2()).collect()),
                phase3: Quantiles::of(ok.iter().map(|o| o.phase3()).collect()),
                peak_force_n: ok.iter().map(|o| o.peak_force_n).reduce(f64::max),
                worst,
            }
        })
        .collect()
}

impl ControllerSummary<'_> {
    fn stable_fraction(&self) -> f64 {
        if self.runs == 0 {
            0.0
        } else {
            self.ok as f64 / self.runs as f64
        }
    }

    fn to_json(&self, sweep: &Sweep) -> serde_json::Value {
        let worst = self.worst.map(|(case, o)| {
            serde_json::json!({
                "run": case.run,
                "status": o.status.name(),
                "phase2_rms_n": o.phase2(),
                "phase3_rms_n": o.phase3(),
                "peak_force_n": o.peak_force_n,
                "guard_tripped_at_s": o.guard_tripped_at_s,
                "heart": sweep.sources[case.heart],
                "gamma_n_per_m": case.tissue[0],
                "beta_n_s_per_m": case.tissue[1],
                "alpha_s": case.tissue[2],
                "gamma_ratio": case.ratios[0],
                "beta_ratio": case.ratios[1],
                "alpha_ratio": case.ratios[2],
                "noise_n": case.noise_n,
                "latency_s": case.latency_s(&sweep.base),
            })
        });
        serde_json::json!({
            "runs": self.runs,
            "stable": self.ok,
            "stable_fraction": self.stable_fraction(),
            "guard_tripped": self.guard,
            "diverged": self.diverged,
            "phase2_rms_n": self.phase2.map(Quantiles::to_json),
            "phase3_rms_n": self.phase3.map(Quantiles::to_json),
            "peak_force_n_max": self.peak_force_n,
            "worst": worst,
        })
    }
}

fn print_table(
    sweep: &Sweep,
    plant: PlantKind,
    report: &Report,
    summary: &[ControllerSummary],
    out: &str,
) {
    println!(
        "sweep {} · scenario {} · {} plant · {} runs ({} run now, {} already in {out}) · {:.1} s on {} threads",
        sweep.file.name,
        sweep.base.name,
        plant.name(),
        report.runs,
        report.done,
        report.skipped,
        report.elapsed_s,
        report.threads
    );
    println!(
        "{:<11} {:>6} {:>8} {:>6} {:>8}  {:>26}  {:>26}  {:>9}",
        "controller",
        "runs",
        "stable",
        "guard",
        "diverged",
        "phase2 rms p50/p90/max (N)",
        "phase3 rms p50/p90/max (N)",
        "peak (N)"
    );
    let q = |q: Option<Quantiles>| {
        q.map_or("-".to_owned(), |q| {
            format!("{:.3} / {:.3} / {:.3}", q.p50, q.p90, q.max)
        })
    };
    for s in summary {
        println!(
            "{:<11} {:>6} {:>7.1}% {:>6} {:>8}  {:>26}  {:>26}  {:>9}",
            s.law,
            s.runs,
            100.0 * s.stable_fraction(),
            s.guard,
            s.diverged,
            q(s.phase2),
            q(s.phase3),
            s.peak_force_n.map_or("-".into(), |p| format!("{p:.2}"))
        );
    }
    for s in summary {
        if let Some((case, o)) = s.worst {
            println!(
                "worst {}: run {} ({}, phase2 {:.3} N): tissue ({:.4}, {:.4}, {:.4}), model ratios ({:.3}, {:.3}, {:.3}), noise {:.2} N, latency {:.1} ms, heart {}",
                s.law,
                case.run,
                o.status.name(),
                o.phase2(),
                case.tissue[0],
                case.tissue[1],
                case.tissue[2],
                case.ratios[0],
                case.ratios[1],
                case.ratios[2],
                case.noise_n,
                1e3 * case.latency_s(&sweep.base),
                sweep.sources[case.heart]
            );
        }
    }
}

// ---------------------------------------------------------------------------
// The heat map.

/// One cell of a heat map.
#[derive(Clone, Debug, Default)]
struct Cell {
    stable: Vec<f64>,
    unstable: usize,
}

impl Cell {
    fn median(&self) -> Option<f64> {
        Quantiles::of(self.stable.clone()).map(|q| q.p50)
    }
}

/// Per controller, `bins × bins` cells (x fastest) over the plot's axes.
fn bin(sweep: &Sweep, results: &[(Case, Outcome)]) -> Result<Vec<Vec<Cell>>> {
    let plot = &sweep.file.plot;
    let bins = plot.bins;
    let (Some(rx), Some(ry)) = (sweep.range(plot.x), sweep.range(plot.y)) else {
        bail!("{}: the plot's axes are not swept", sweep.shown);
    };
    let index = |v: f64, (lo, hi, scale): (f64, f64, Scale)| {
        let u = match scale {
            Scale::Linear => (v - lo) / (hi - lo),
            Scale::Log => (v / lo).ln() / (hi / lo).ln(),
        };
        ((u * bins as f64).floor().max(0.0) as usize).min(bins - 1)
    };
    let mut cells = vec![vec![Cell::default(); bins * bins]; sweep.laws.len()];
    for (case, o) in results {
        let i = index(sweep.value(case, plot.x), rx);
        let j = index(sweep.value(case, plot.y), ry);
        let cell = &mut cells[case.controller][i + bins * j];
        if o.status == Status::Ok {
            cell.stable.push(o.metric(plot.metric));
        } else {
            cell.unstable += 1;
        }
    }
    Ok(cells)
}

/// Viridis, from its published anchor colours.
fn viridis(u: f64) -> RGBColor {
    const ANCHORS: [(u8, u8, u8); 9] = [
        (68, 1, 84),
        (71, 44, 122),
        (59, 81, 139),
        (44, 113, 142),
        (33, 144, 141),
        (39, 173, 129),
        (92, 200, 99),
        (170, 220, 50),
        (253, 231, 37),
    ];
    let u = if u.is_finite() {
        u.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let x = u * (ANCHORS.len() - 1) as f64;
    let i = (x.floor() as usize).min(ANCHORS.len() - 2);
    let f = x - i as f64;
    let (a, b) = (ANCHORS[i], ANCHORS[i + 1]);
    let mix = |p: u8, q: u8| (p as f64 + f * (q as f64 - p as f64)).round() as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

const UNSTABLE: RGBColor = RGBColor(200, 30, 30);
const EMPTY: RGBColor = RGBColor(225, 225, 225);

fn draw_heatmap(
    path: &Path,
    sweep: &Sweep,
    plant: PlantKind,
    results: &[(Case, Outcome)],
) -> Result<()> {
    let cells = bin(sweep, results)?;
    let plot = &sweep.file.plot;
    // One log colour scale for every panel.
    let medians: Vec<f64> = cells
        .iter()
        .flatten()
        .filter_map(Cell::median)
        .filter(|m| *m > 0.0 && m.is_finite())
        .collect();
    let lo = medians.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = medians.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let (lo, hi) = if lo.is_finite() && hi > lo * 1.0001 {
        (lo.log10(), hi.log10())
    } else if lo.is_finite() {
        (lo.log10() - 0.5, lo.log10() + 0.5)
    } else {
        (-2.0, 0.0)
    };
    let colour = |v: f64| viridis((v.log10() - lo) / (hi - lo));

    let n = sweep.laws.len();
    let columns = n.min(3);
    let rows = n.div_ceil(columns);
    let (panel_w, panel_h, bar_w, title_h) = (560u32, 540u32, 160u32, 80u32);
    let size = (
        panel_w * columns as u32 + bar_w,
        panel_h * rows as u32 + title_h,
    );
    let root = BitMapBackend::new(path, size).into_drawing_area();
    let err =
        |e: &dyn std::fmt::Display| anyhow!("{}: cannot draw the heat map: {e}", path.display());
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let (head, body) = root.split_vertically(title_h);
    head.draw(&Text::new(
        format!(
            "{} · {} plant · {} runs · colour: median {} of the runs that held, per cell",
            sweep.file.name,
            plant.name(),
            results.len(),
            plot.metric.label()
        ),
        (16, 12),
        ("sans-serif", 22),
    ))
    .map_err(|e| err(&e))?;
    head.draw(&Text::new(
        "red: every run of the cell tripped the force guard (force above its limit) or diverged · × some runs did · grey: no run · + exact model · ○ the scenario's own model"
            .to_owned(),
        (16, 48),
        ("sans-serif", 15),
    ))
    .map_err(|e| err(&e))?;
    let (panels, bar) = body.split_horizontally(panel_w * columns as u32);
    let (rx, ry) = (
        sweep.range(plot.x).unwrap_or((0.0, 1.0, Scale::Linear)),
        sweep.range(plot.y).unwrap_or((0.0, 1.0, Scale::Linear)),
    );
    let edge = |(lo, hi, scale): (f64, f64, Scale), k: usize| {
        let u = k as f64 / plot.bins as f64;
        match scale {
            Scale::Linear => lo + u * (hi - lo),
            Scale::Log => lo * (hi / lo).powf(u),
        }
    };
    for (c, area) in panels
        .split_evenly((rows, columns))
        .iter()
        .enumerate()
        .take(n)
    {
        let stable: usize = cells[c].iter().map(|k| k.stable.len()).sum();
        let total: usize = stable + cells[c].iter().map(|k| k.unstable).sum::<usize>();
        let cell_medians: Vec<f64> = cells[c].iter().filter_map(Cell::median).collect();
        let span = match (
            cell_medians.iter().copied().reduce(f64::min),
            cell_medians.iter().copied().reduce(f64::max),
        ) {
            (Some(a), Some(b)) => format!(" · cells {a:.3}–{b:.3} N"),
            _ => String::new(),
        };
        let caption = format!(
            "{} · {:.1} % of {} held{span}",
            sweep.laws[c].name(),
            if total > 0 {
                100.0 * stable as f64 / total as f64
            } else {
                0.0
            },
            total
        );
        let mut chart = ChartBuilder::on(area)
            .caption(caption, ("sans-serif", 20))
            .margin(14)
            .x_label_area_size(46)
            .y_label_area_size(60)
            .build_cartesian_2d(rx.0..rx.1, ry.0..ry.1)
            .map_err(|e| err(&e))?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc(plot.x.label())
            .y_desc(plot.y.label())
            .label_style(("sans-serif", 14))
            .axis_desc_style(("sans-serif", 16))
            .draw()
            .map_err(|e| err(&e))?;
        for j in 0..plot.bins {
            for i in 0..plot.bins {
                let cell = &cells[c][i + plot.bins * j];
                let (x0, x1) = (edge(rx, i), edge(rx, i + 1));
                let (y0, y1) = (edge(ry, j), edge(ry, j + 1));
                let fill = match cell.median() {
                    Some(m) => colour(m),
                    None if cell.unstable > 0 => UNSTABLE,
                    None => EMPTY,
                };
                chart
                    .draw_series(std::iter::once(Rectangle::new(
                        [(x0, y0), (x1, y1)],
                        fill.filled(),
                    )))
                    .map_err(|e| err(&e))?;
                if cell.unstable > 0 && !cell.stable.is_empty() {
                    let (xm, ym) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
                    chart
                        .draw_series(std::iter::once(Cross::new(
                            (xm, ym),
                            4,
                            UNSTABLE.stroke_width(2),
                        )))
                        .map_err(|e| err(&e))?;
                }
            }
        }
        // The exact model and the scenario's own model, where they show.
        let point = |p: Param| match p {
            Param::GammaRatio | Param::BetaRatio | Param::AlphaRatio => Some(1.0),
            _ => None,
        };
        let inside = |(x, y): (f64, f64)| x >= rx.0 && x <= rx.1 && y >= ry.0 && y <= ry.1;
        if let (Some(x), Some(y)) = (point(plot.x), point(plot.y))
            && inside((x, y))
        {
            chart
                .draw_series(std::iter::once(Cross::new(
                    (x, y),
                    7,
                    WHITE.stroke_width(3),
                )))
                .map_err(|e| err(&e))?;
        }
        let own = |p: Param| match p {
            Param::GammaRatio => Some(sweep.base_ratios[0]),
            Param::BetaRatio => Some(sweep.base_ratios[1]),
            Param::AlphaRatio => Some(sweep.base_ratios[2]),
            Param::GammaNPerM => Some(sweep.base.tissue.gamma_n_per_m),
            Param::BetaNSPerM => Some(sweep.base.tissue.beta_n_s_per_m),
            Param::AlphaS => Some(sweep.base.tissue.alpha_s),
            Param::NoiseN => Some(sweep.base.sensor.noise_n),
            Param::LatencyS => Some(0.0),
        };
        if let (Some(x), Some(y)) = (own(plot.x), own(plot.y))
            && inside((x, y))
        {
            chart
                .draw_series(std::iter::once(Circle::new(
                    (x, y),
                    7,
                    WHITE.stroke_width(3),
                )))
                .map_err(|e| err(&e))?;
        }
    }
    // The colour bar: the log scale, labelled in newtons.
    let mut chart = ChartBuilder::on(&bar)
        .margin_top(40)
        .margin_bottom(60)
        .margin_left(4)
        .margin_right(30)
        .y_label_area_size(90)
        .build_cartesian_2d(0.0..1.0, lo..hi)
        .map_err(|e| err(&e))?;
    let steps = 100;
    chart
        .draw_series((0..steps).map(|k| {
            let (a, b) = (
                lo + (hi - lo) * k as f64 / steps as f64,
                lo + (hi - lo) * (k + 1) as f64 / steps as f64,
            );
            Rectangle::new(
                [(0.0, a), (1.0, b)],
                viridis((k as f64 + 0.5) / steps as f64).filled(),
            )
        }))
        .map_err(|e| err(&e))?;
    chart
        .configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_desc(plot.metric.label())
        .label_style(("sans-serif", 14))
        .axis_desc_style(("sans-serif", 16))
        .y_labels(8)
        .y_label_formatter(&|v| {
            let n = 10f64.powf(*v);
            if n >= 0.1 {
                format!("{n:.2}")
            } else {
                format!("{n:.3}")
            }
        })
        .draw()
        .map_err(|e| err(&e))?;
    root.present()
        .map_err(|e| err(&e))
        .with_context(|| format!("{}: cannot write", path.display()))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    const SHIPPED: &str = include_str!("../../../config/sweeps/paper-fig7-mismatch.toml");

    fn workspace() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
    }

    fn shipped() -> Sweep {
        // The shipped file names a recording relative to the workspace.
        let recording = "recordings/heart-synthetic-72bpm.mcap";
        assert!(SHIPPED.contains(recording));
        let path = workspace().join(recording).display().to_string();
        Sweep::parse(
            &SHIPPED.replace(recording, &path),
            "paper-fig7-mismatch.toml",
        )
        .unwrap()
    }

    fn minimal(extra: &str) -> Result<Sweep> {
        let text = format!(
            "name = \"t\"\nscenario = \"paper-fig7\"\nruns = 10\nseed = 1\ncontrollers = [\"kb-dob\", \"paper\"]\n{extra}"
        );
        Sweep::parse(&text, "t.toml")
    }

    #[test]
    fn draws_are_deterministic_per_index_and_shared_by_the_controllers() {
        let s = shipped();
        for r in [0, 1, 2, 3, 777, 9_999] {
            assert_eq!(s.case(r), s.case(r));
        }
        let (a, b) = (s.case(10), s.case(11));
        assert_eq!((a.draw, b.draw), (5, 5));
        assert_eq!((a.controller, b.controller), (0, 1));
        assert_eq!(
            (a.tissue, a.ratios, a.noise_n, a.seed, a.heart),
            (b.tissue, b.ratios, b.noise_n, b.seed, b.heart)
        );
        assert_ne!(s.case(12).tissue, a.tissue);
        // Another seed, other draws.
        let mut t = shipped();
        t.file.seed += 1;
        assert_ne!(t.case(10).tissue, a.tissue);
    }

    #[test]
    fn draws_cover_their_ranges_and_respect_the_log_scale() {
        let s = shipped();
        let cases: Vec<Case> = (0..4000).step_by(2).map(|r| s.case(r)).collect();
        let g: Vec<f64> = cases.iter().map(|c| c.tissue[0]).collect();
        assert!(g.iter().all(|v| (80.0..=320.0).contains(v)));
        // Log-uniform on [80, 320]: the geometric middle 160 splits it in half.
        let below = g.iter().filter(|v| **v < 160.0).count() as f64 / g.len() as f64;
        assert!((below - 0.5).abs() < 0.05, "{below}");
        let r: Vec<f64> = cases.iter().map(|c| c.ratios[1]).collect();
        assert!(r.iter().all(|v| (0.5..=1.5).contains(v)));
        let below = r.iter().filter(|v| **v < 1.0).count() as f64 / r.len() as f64;
        assert!((below - 0.5).abs() < 0.05, "{below}");
        // Latency in whole ticks up to 20 ms, both hearts drawn.
        assert!(cases.iter().all(|c| c.latency_ticks <= 29));
        assert!(cases.iter().any(|c| c.heart == 0) && cases.iter().any(|c| c.heart == 1));
    }

    #[test]
    fn unswept_keys_keep_the_scenario_s_values() {
        let s = minimal("").unwrap();
        let c = s.case(3);
        let sc = s.scenario(&c, LawKind::Paper);
        assert_eq!(sc.tissue_params(), s.base.tissue_params());
        let m = sc.model_params();
        assert!((m.gamma_n_per_m - 150.0).abs() < 1e-9);
        assert!((m.beta_n_s_per_m - 40.0).abs() < 1e-9);
        assert!((m.alpha_s - 0.1).abs() < 1e-12);
        assert_eq!(sc.sensor.noise_n, 1.2);
        assert_eq!(c.latency_ticks, 0);
        assert_eq!(sc.controller.law, "paper");
        assert_eq!(sc.seed, c.seed);
    }

    #[test]
    fn bad_files_name_the_file_the_key_and_the_range() {
        let cases = [
            (
                "[model]\ngamma_ratio = { min = 0.0, max = 1.5 }",
                "t.toml: model.gamma_ratio.min = 0 is out of range (0, 10]",
            ),
            (
                "[model]\nbeta_ratio = { min = 1.5, max = 0.5 }",
                "t.toml: model.beta_ratio.min = 1.5 is out of range",
            ),
            (
                "[sensor]\nnoise_n = { min = 0.0, max = 11.0 }",
                "t.toml: sensor.noise_n.max = 11 is out of range [0, 10]",
            ),
            (
                "[plot]\nbins = 1",
                "t.toml: plot.bins = 1 is out of range [2, 200]",
            ),
            ("[tissue]\nsurprise = 1", "t.toml: "),
            (
                "[model]\ngamma_ratio = { min = 0.5, max = 1.5, scale = \"cubic\" }",
                "t.toml: ",
            ),
            (
                "[heart]\nsources = []",
                "t.toml: heart.sources = [] is out of range",
            ),
            (
                "[tissue]\nalpha_s = { min = 0.002, max = 0.07 }\n[model]\nalpha_ratio = { min = 0.5, max = 1.5 }",
                "t.toml: the corner tissue",
            ),
        ];
        for (extra, want) in cases {
            let e = minimal(extra).err().expect(extra).to_string();
            assert!(e.starts_with(want), "{extra}: {e}");
            assert!(!e.contains('\n'), "{e}");
        }
        let e = minimal("[tissue]\nsurprise = 1").err().unwrap().to_string();
        assert!(e.contains("surprise"), "{e}");
        let e = Sweep::parse(
            "name = \"t\"\nscenario = \"paper-fig7\"\nruns = 10\nseed = 1\ncontrollers = [\"magic\"]",
            "t.toml",
        )
        .err()
        .unwrap()
        .to_string();
        assert!(
            e.starts_with("t.toml: controllers[0] = \"magic\" is out of range kb-dob"),
            "{e}"
        );
    }

    #[test]
    fn rows_round_trip_through_the_csv() {
        let s = shipped();
        let case = s.case(41);
        let o = Outcome {
            status: Status::Guard,
            guard_tripped_at_s: Some(1.2859),
            stopped_at_s: None,
            phase2_rms_n: [0.1, 0.2, 0.30000000000000004],
            phase3_rms_n: [1.0, 2.0, 3.0],
            phase2_max_abs_n: 0.7,
            peak_force_n: 10.25,
        };
        let line = format!("{},{}", case.csv_prefix(&s), o.csv_suffix());
        let fields: Vec<&str> = line.split(',').collect();
        assert_eq!(fields.len(), COLUMNS);
        assert_eq!(HEADER.split(',').count(), COLUMNS);
        assert_eq!(Outcome::parse(&fields[PREFIX_COLUMNS..]), Some(o));
        assert_eq!(fields[..PREFIX_COLUMNS].join(","), case.csv_prefix(&s));
    }

    #[test]
    fn the_signature_changes_with_what_changes_the_results_only() {
        let robot = D2m2::default_model().unwrap();
        let s = shipped();
        let a = s.signature(PlantKind::Reduced, &robot).unwrap();
        let full = s.signature(PlantKind::Full, &robot).unwrap();
        let mut t = shipped();
        t.file.runs = 20;
        t.file.plot.bins = 7;
        let same = t.signature(PlantKind::Reduced, &robot).unwrap();
        t.file.seed = 3;
        let other = t.signature(PlantKind::Reduced, &robot).unwrap();
        assert_eq!(a, same);
        assert_ne!(a, full);
        assert_ne!(a, other);
        assert!(a.starts_with("# beatforce-sweep v1 name=paper-fig7-mismatch plant=reduced hash="));
    }

    #[test]
    fn quantiles_are_nearest_rank() {
        let q = Quantiles::of((1..=100).map(f64::from).collect()).unwrap();
        assert_eq!((q.p50, q.p90, q.p99, q.max), (50.0, 90.0, 99.0, 100.0));
        assert_eq!(Quantiles::of(vec![]), None);
        let one = Quantiles::of(vec![3.0]).unwrap();
        assert_eq!((one.p50, one.max), (3.0, 3.0));
    }

    #[test]
    fn binning_puts_runs_in_their_cells() {
        let s = shipped();
        let results: Vec<(Case, Outcome)> = (0..200)
            .map(|r| {
                let case = s.case(r);
                let status = if r % 7 == 0 {
                    Status::Guard
                } else {
                    Status::Ok
                };
                let o = Outcome {
                    status,
                    guard_tripped_at_s: None,
                    stopped_at_s: None,
                    phase2_rms_n: [case.ratios[0]; 3],
                    phase3_rms_n: [0.0; 3],
                    phase2_max_abs_n: 0.0,
                    peak_force_n: 0.0,
                };
                (case, o)
            })
            .collect();
        let cells = bin(&s, &results).unwrap();
        assert_eq!(cells.len(), 2);
        let bins = s.file.plot.bins;
        for (c, panel) in cells.iter().enumerate() {
            let n: usize = panel.iter().map(|k| k.stable.len() + k.unstable).sum();
            assert_eq!(n, 100);
            for (idx, cell) in panel.iter().enumerate() {
                let i = idx % bins;
                // The metric is γ̂/γ itself: it lies in its column's interval.
                let (lo, hi) = (
                    0.5 + i as f64 / bins as f64,
                    0.5 + (i + 1) as f64 / bins as f64,
                );
                assert!(
                    cell.stable
                        .iter()
                        .all(|v| *v >= lo - 1e-12 && *v < hi + 1e-12),
                    "{c} {idx}"
                );
            }
        }
    }

    #[test]
    fn viridis_runs_from_purple_to_yellow() {
        assert_eq!(viridis(0.0), RGBColor(68, 1, 84));
        assert_eq!(viridis(1.0), RGBColor(253, 231, 37));
        assert_eq!(viridis(f64::NAN), viridis(0.0));
        assert_eq!(viridis(2.0), viridis(1.0));
    }
}
