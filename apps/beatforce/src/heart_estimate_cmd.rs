//! `beatforce heart estimate`: an online estimator on the emulated da Vinci
//! tracking stream of a heart motion, scored against its ground truth.

use crate::plot::{AxisCurve, draw_xyz};
use anyhow::{Context, Result, bail};
use beatforce_app::TrackingArgs;
use beatforce_estimate::{EvalOptions, EvalReport, evaluate};
use beatforce_heart::HeartSource;
use beatforce_heart::{HeartMotion, Tracker, TrackerConfig, TrackingSample};
use serde::Serialize;
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct Args {
    /// Heart motion: a recording (CSV t,x,y,z or MCAP), or synthetic[:BPM[:HRV]].
    #[arg(long)]
    pub heart: String,
    #[command(flatten)]
    pub tracking: TrackingArgs,
    /// Length of a synthetic run, s (a recording runs over its own span).
    #[arg(long, default_value_t = 30.0)]
    pub duration_s: f64,
    /// Seed of the tracker (noise, drops) and of the synthetic heart.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Print exactly one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Draw truth, tracking samples and estimate per axis into this PNG.
    #[arg(long)]
    pub plot: Option<PathBuf>,
}

#[derive(Serialize)]
struct JsonReport<'a> {
    estimator: &'a str,
    heart: &'a str,
    rms_pos_mm: f64,
    rms_vel_mm_s: f64,
    rms_acc_mm_s2: f64,
    converged_after_s: Option<f64>,
    truth_residual_mm: Option<f64>,
    rate_hz: f64,
    latency_ms: f64,
    samples: usize,
    rejected_outliers: u64,
}

pub fn run(args: Args) -> Result<()> {
    let t = &args.tracking;
    let estimator = t.estimator()?;
    if !(args.duration_s.is_finite() && args.duration_s > 5.0 && args.duration_s <= 3600.0) {
        bail!("--duration-s {}: out of range (5, 3600]", args.duration_s);
    }
    let source = HeartSource::load(&args.heart, args.seed)?;
    let (Some(truth), Some(tracked)) = (source.truth(), source.tracked()) else {
        bail!("--heart none: nothing to estimate");
    };
    let (duration_s, residual) = match &source {
        HeartSource::Recording {
            span_s,
            truth_residual_m,
            ..
        } => (*span_s, Some(*truth_residual_m)),
        _ => (args.duration_s, None),
    };
    let samples =
        track(tracked, t.tracker(&source, args.seed), duration_s).context("tracking emulation")?;
    let opts = EvalOptions {
        trace_every: if args.plot.is_some() { 10 } else { 0 },
        ..EvalOptions::default()
    };
    let report = evaluate(&estimator, truth, &samples, &opts).context("evaluation")?;
    if let Some(path) = &args.plot {
        draw(path, &args, &samples, &report)?;
    }
    if args.json {
        let j = JsonReport {
            estimator: report.estimator,
            heart: &args.heart,
            rms_pos_mm: report.rms_pos_mm,
            rms_vel_mm_s: report.rms_vel_mm_s,
            rms_acc_mm_s2: report.rms_acc_mm_s2,
            converged_after_s: report.converged_after_s,
            truth_residual_mm: residual.map(|r| r * 1e3),
            rate_hz: t.rate_hz,
            latency_ms: t.latency_ms,
            samples: samples.len(),
            rejected_outliers: report.rejected_outliers,
        };
        println!("{}", serde_json::to_string_pretty(&j)?);
    } else {
        println!(
            "{} on {} ({} frames at {} Hz, {} ms late)",
            report.estimator,
            args.heart,
            samples.len(),
            t.rate_hz,
            t.latency_ms
        );
        println!("  rms position error      {:8.3} mm", report.rms_pos_mm);
        println!("  rms velocity error      {:8.2} mm/s", report.rms_vel_mm_s);
        println!(
            "  rms acceleration error  {:8.1} mm/s²",
            report.rms_acc_mm_s2
        );
        match report.converged_after_s {
            Some(t) => println!("  converged after         {t:8.2} s"),
            None => println!("  never converged"),
        }
        if let Some(r) = residual {
            println!(
                "  recording about its smooth truth: {:.3} mm RMS (3D)",
                r * 1e3
            );
        }
    }
    Ok(())
}

/// The tracking stream of `motion` over `[0, duration_s]`, arrival order.
pub fn track(
    motion: &dyn HeartMotion,
    cfg: TrackerConfig,
    duration_s: f64,
) -> Result<Vec<TrackingSample>> {
    let tracker = Tracker::new(motion, cfg)?;
    Ok(tracker
        .take_while(|s| s.capture_time_s <= duration_s)
        .collect())
}

fn draw(path: &Path, args: &Args, samples: &[TrackingSample], r: &EvalReport) -> Result<()> {
    let t: Vec<f64> = r.trace.iter().map(|p| p.estimate.time_s).collect();
    let ts: Vec<f64> = samples.iter().map(|s| s.capture_time_s).collect();
    let mm = |f: &dyn Fn(usize) -> Vec<f64>| -> [Vec<f64>; 3] { [0, 1, 2].map(f) };
    let curves = [
        AxisCurve {
            label: "tracking samples (at capture)",
            t_s: &ts,
            xyz: mm(&|i| samples.iter().map(|s| s.position_m[i] * 1e3).collect()),
        },
        AxisCurve {
            label: "truth",
            t_s: &t,
            xyz: mm(&|i| {
                r.trace
                    .iter()
                    .map(|p| p.truth.position_m[i] * 1e3)
                    .collect()
            }),
        },
        AxisCurve {
            label: "estimate",
            t_s: &t,
            xyz: mm(&|i| {
                r.trace
                    .iter()
                    .map(|p| p.estimate.motion.position_m[i] * 1e3)
                    .collect()
            }),
        },
    ];
    let name = Path::new(&args.heart)
        .file_name()
        .map_or(args.heart.clone(), |n| n.to_string_lossy().into_owned());
    let title = format!(
        "{} on {name} · {} Hz, {} ms",
        r.estimator, args.tracking.rate_hz, args.tracking.latency_ms
    );
    draw_xyz(path, &title, "position (mm)", &curves)
}
