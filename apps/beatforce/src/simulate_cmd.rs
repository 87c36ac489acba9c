//! `beatforce simulate`: the paper's Section IV study, and beyond.

use crate::plot::{AxisCurve, draw_xyz};
use anyhow::{Context, Result, bail};
use beatforce_app::TrackingArgs;
use beatforce_control::LawKind;
use beatforce_d2m2::D2m2;
use beatforce_heart::HeartSource;
use beatforce_sim::{EstimatedHeart, RunOptions, RunResult, Scenario, Simulation};
use serde::Serialize;
use std::path::{Path, PathBuf};

/// Help text listing the laws, the shipped one first.
const CONTROLLER_HELP: &str = "Control law: kb-dob (default, the product's: unbiased disturbance-observer law), \
paper (eq 16), paper-eq11 (eq 11, filtered dF/dt), elastic (F = kx with motion feed-forward, Yuen 2010), \
pi (PI force control, no heart feed-forward)";

#[derive(clap::Args)]
pub struct Args {
    /// Scenario: a bundled name (paper-fig6, paper-fig7) or a TOML path.
    #[arg(long)]
    pub scenario: String,
    #[arg(long, help = CONTROLLER_HELP)]
    pub controller: Option<String>,
    /// True tissue per axis, GAMMA,BETA,ALPHA (N/m, N·s/m, s).
    #[arg(long, value_name = "G,B,A")]
    pub tissue: Option<String>,
    /// The controller's tissue model, GAMMA,BETA,ALPHA.
    #[arg(long, value_name = "G,B,A")]
    pub model: Option<String>,
    /// Force-sensor noise: uniform white noise in ±N newtons.
    #[arg(long, value_name = "N")]
    pub noise_n: Option<f64>,
    /// Heart motion recording (CSV t,x,y,z in s and m, ≥ 20 Hz, or MCAP),
    /// smoothed and looped; its start becomes the heart position when the
    /// motion is introduced.
    #[arg(long, value_name = "PATH")]
    pub heart: Option<PathBuf>,
    /// Seed of the noise (and of the synthetic heart).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Simulated duration, s (overrides the scenario's).
    #[arg(long, value_name = "S")]
    pub duration: Option<f64>,
    /// Close the loop on an online estimate of the heart motion from the
    /// emulated da Vinci tracking instead of the true motion.
    #[arg(long)]
    pub heart_estimated: bool,
    /// With --heart-estimated: the tracking and the estimator.
    #[command(flatten)]
    pub tracking: TrackingArgs,
    /// Print exactly one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Draw force and command against time for the three axes (the paper's
    /// Fig 6 / Fig 7) into this PNG.
    #[arg(long)]
    pub plot: Option<PathBuf>,
}

/// `G,B,A` → three positive finite numbers.
fn parse_triplet(flag: &str, text: &str) -> Result<[f64; 3]> {
    let v: Vec<f64> = text
        .split(',')
        .map(|c| c.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .with_context(|| format!("--{flag} {text}: expected GAMMA,BETA,ALPHA (three numbers)"))?;
    match v.as_slice() {
        [g, b, a] if v.iter().all(|x| x.is_finite() && *x > 0.0) => Ok([*g, *b, *a]),
        _ => bail!("--{flag} {text}: expected three positive numbers GAMMA,BETA,ALPHA"),
    }
}

/// Applies the flags to the scenario (flags win).
pub fn apply_overrides(s: &mut Scenario, args: &Args) -> Result<()> {
    if let Some(c) = &args.controller {
        if LawKind::from_name(c).is_none() {
            bail!("--controller {c}: unknown (kb-dob, paper, paper-eq11, elastic, pi)");
        }
        s.controller.law = c.clone();
    }
    if let Some(t) = &args.tissue {
        let [g, b, a] = parse_triplet("tissue", t)?;
        (
            s.tissue.gamma_n_per_m,
            s.tissue.beta_n_s_per_m,
            s.tissue.alpha_s,
        ) = (g, b, a);
    }
    if let Some(m) = &args.model {
        let [g, b, a] = parse_triplet("model", m)?;
        (
            s.controller.gamma_n_per_m,
            s.controller.beta_n_s_per_m,
            s.controller.alpha_s,
        ) = (g, b, a);
    }
    if let Some(n) = args.noise_n {
        s.sensor.noise = if n > 0.0 {
            "uniform".into()
        } else {
            "none".into()
        };
        s.sensor.noise_n = n;
    }
    if let Some(seed) = args.seed {
        s.seed = seed;
    }
    if let Some(d) = args.duration {
        s.duration_s = d;
    }
    if let Some(h) = &args.heart {
        s.heart.source = h.display().to_string();
    }
    s.validate("command line")?;
    Ok(())
}

#[derive(Serialize)]
pub struct JsonAxis {
    pub phase2_rms_n: f64,
    pub phase2_max_abs_n: f64,
    pub phase3_rms_n: f64,
    pub peak_force_n: f64,
}

#[derive(Serialize)]
pub struct JsonAxes {
    pub x: JsonAxis,
    pub y: JsonAxis,
    pub z: JsonAxis,
}

#[derive(Serialize)]
struct JsonReport<'a> {
    controller: &'a str,
    scenario: &'a str,
    heart: &'a str,
    axes: JsonAxes,
    peak_force_n: f64,
    guard_tripped_at_s: Option<f64>,
    stopped: Option<String>,
    steps: usize,
    /// With --heart-estimated: the estimator and when its feed-forward
    /// first became usable.
    heart_estimator: Option<&'a str>,
    estimate_usable_at_s: Option<f64>,
    /// A console-driven scenario's task metrics.
    #[serde(skip_serializing_if = "Option::is_none")]
    contact: Option<serde_json::Value>,
}

pub fn json_axes(r: &RunResult) -> JsonAxes {
    let a = |i: usize| JsonAxis {
        phase2_rms_n: r.axes[i].phase2_rms_n,
        phase2_max_abs_n: r.axes[i].phase2_max_abs_n,
        phase3_rms_n: r.axes[i].phase3_rms_n,
        peak_force_n: r.axes[i].peak_force_n,
    };
    JsonAxes {
        x: a(0),
        y: a(1),
        z: a(2),
    }
}

pub fn run(args: Args) -> Result<()> {
    let mut scenario = Scenario::load(&args.scenario)?;
    if args.controller.is_none() {
        scenario.controller.law = LawKind::SHIPPED.name().to_owned();
    }
    apply_overrides(&mut scenario, &args)?;
    let heart = HeartSource::load(&scenario.heart.source, scenario.seed)?;
    let robot = D2m2::default_model().context("robot model")?;
    let sim = Simulation::new(&scenario, &robot).context("cannot build the simulation")?;
    let opts = RunOptions {
        trace_every: if args.plot.is_some() { 10 } else { 0 },
    };
    let estimator;
    let estimated = if args.heart_estimated {
        let Some(tracked) = heart.tracked() else {
            bail!("--heart-estimated needs heart motion (the scenario's heart source is none)");
        };
        estimator = args.tracking.estimator()?;
        let tracker = args.tracking.tracker(&heart, scenario.seed);
        Some(EstimatedHeart {
            tracked,
            tracker,
            estimator: &estimator,
            blend_s: args.tracking.blend_s,
        })
    } else {
        None
    };
    let result = sim
        .run_with(heart.truth(), estimated.as_ref(), &opts)
        .context("cannot run the simulation")?;
    if let Some(path) = &args.plot {
        draw(path, &scenario, &result)?;
    }
    if args.json {
        let report = JsonReport {
            controller: result.law,
            scenario: &scenario.name,
            heart: &scenario.heart.source,
            axes: json_axes(&result),
            peak_force_n: result.peak_force_n(),
            guard_tripped_at_s: result.guard_tripped_at_s,
            stopped: result
                .stopped
                .as_ref()
                .map(|(t, why)| format!("{why} at t = {t:.4} s")),
            steps: result.steps,
            heart_estimator: args
                .heart_estimated
                .then_some(args.tracking.estimator.as_str()),
            estimate_usable_at_s: result.estimate_usable_at_s,
            contact: result.contact.as_ref().map(beatforce_app::contact_json),
        };
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!(
            "scenario {} · controller {} · heart {} · seed {}",
            scenario.name, result.law, scenario.heart.source, scenario.seed
        );
        println!(
            "{:<5} {:>15} {:>18} {:>15} {:>15}",
            "axis", "phase2 rms (N)", "phase2 max|e| (N)", "phase3 rms (N)", "peak force (N)"
        );
        for (name, a) in ["x", "y", "z"].iter().zip(&result.axes) {
            println!(
                "{:<5} {:>15.4} {:>18.4} {:>15.4} {:>15.3}",
                name, a.phase2_rms_n, a.phase2_max_abs_n, a.phase3_rms_n, a.peak_force_n
            );
        }
        if let Some(t) = result.guard_tripped_at_s {
            println!(
                "force guard tripped at t = {t:.3} s: the law was overridden (retract and hold)"
            );
        }
        if let Some((t, why)) = &result.stopped {
            println!("the plant diverged at t = {t:.4} s: {why}");
        }
    }
    Ok(())
}

fn draw(path: &Path, scenario: &Scenario, r: &RunResult) -> Result<()> {
    let t: Vec<f64> = r.trace.iter().map(|p| p.t_s).collect();
    let column = |f: fn(&beatforce_sim::TracePoint) -> [f64; 3]| -> [Vec<f64>; 3] {
        [0, 1, 2].map(|i| r.trace.iter().map(|p| f(p)[i]).collect())
    };
    // Measured first (underneath), the true contact force last (on top).
    let curves = [
        AxisCurve {
            label: "measured",
            t_s: &t,
            xyz: column(|p| p.measured_n),
        },
        AxisCurve {
            label: "command",
            t_s: &t,
            xyz: column(|p| p.desired_n),
        },
        AxisCurve {
            label: "contact force",
            t_s: &t,
            xyz: column(|p| p.force_n),
        },
    ];
    let title = format!(
        "{} · {} (force tracking, paper Fig {})",
        scenario.name,
        r.law,
        if scenario.sensor.noise_n > 0.0 { 7 } else { 6 }
    );
    draw_xyz(path, &title, "force (N)", &curves)
}
