//! `beatforce replay FILE.mcap`: re-runs a recorded session's control step
//! on its recorded inputs and compares the torques with the recorded ones.
//!
//! The scenario and controller are rebuilt from the recording's
//! `beatforce.session` metadata (`Scenario::load(meta.scenario)`, its
//! duration and heart overrides, the law: `--controller` or the recorded
//! one, the recorded heart feed, desired-force source and `blend_s`). Then,
//! for each recorded `JointTorqueCommand` in order, the inputs it was
//! computed from are looked up: the `JointState` and `TipWrench` of its
//! `answers_step`, the `HeartEstimate` whose `seq` is its `heart_seq` (if
//! non-zero), the `ConsoleCommand` whose `seq` is its `console_seq` (if
//! non-zero), and, if the session fed the truth, the `HeartTruth` stamped as
//! the joint state; `ControlLoop::step` (the code the force-controller
//! process runs) computes the torque again.
//!
//! The report: commands recorded and replayed, commands identical (bitwise
//! τ equality), max |Δτ| per joint (N·m), the first differing step, and
//! the inputs the recording lacked. Differences are a result: exit 0 either
//! way; a bad file or flag is one line on stderr, exit 2.

use anyhow::{Context, Result, bail};
use beatforce_app::{ControlLoop, DesiredForce, HeartFeed, TickInputs};
use beatforce_control::LawKind;
use beatforce_d2m2::D2m2;
use beatforce_ipc::{JointTorqueCommand, Message};
use beatforce_recording::{RecordedDesiredForce, RecordedHeartFeed, Recording};
use beatforce_sim::Scenario;
use serde::Serialize;
use std::collections::HashMap;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// The session recording (written by the recorder).
    file: PathBuf,
    /// Control law to replay with (default: the recorded one): kb-dob,
    /// paper, paper-eq11, elastic, pi.
    #[arg(long, value_name = "NAME")]
    controller: Option<String>,
    /// Print exactly one JSON object.
    #[arg(long)]
    json: bool,
    /// Read an unfinished or damaged recording (e.g. the FILE.mcap.partial
    /// of a killed recorder) up to its last complete chunk instead of
    /// refusing it; what was kept and dropped goes to stderr as one line.
    #[arg(long)]
    recover: bool,
}

/// What a replay found.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReplayReport {
    /// The recording.
    pub file: String,
    /// The law replayed.
    pub controller: String,
    /// The law recorded.
    pub recorded_controller: String,
    /// The session's heart feed.
    pub heart_input: &'static str,
    /// The session's desired-force source.
    pub desired_force: &'static str,
    /// Torque commands in the recording.
    pub commands: usize,
    /// Commands re-computed (those whose joint state and tip force were recorded).
    pub replayed: usize,
    /// Re-computed commands whose five torques are bit-identical.
    pub identical: usize,
    /// Largest |Δτ| per joint over the replayed commands, N·m.
    pub max_abs_diff_nm: [f64; 5],
    /// `answers_step` of the first command that differs (not identical, or
    /// not replayable).
    pub first_differing_step: Option<u64>,
    /// Commands skipped: no joint state or tip force of their step recorded.
    pub missing_tick: usize,
    /// Commands whose `heart_seq` names an estimate not in the recording.
    pub missing_estimate: usize,
    /// Commands whose `console_seq` names a console command not in the recording.
    pub missing_console: usize,
    /// Commands without a heart truth of their stamp (truth-fed sessions only).
    pub missing_truth: usize,
    /// Messages in the file per channel (every channel of the system is listed).
    pub channels: std::collections::BTreeMap<String, usize>,
}

/// The first message of each key (a restarted publisher may repeat one).
fn index_by<T, K: std::hash::Hash + Eq>(v: &[T], key: impl Fn(&T) -> K) -> HashMap<K, &T> {
    let mut m = HashMap::with_capacity(v.len());
    for x in v {
        m.entry(key(x)).or_insert(x);
    }
    m
}

/// The matching and comparison, with the control step as a closure (the
/// real one is `ControlLoop::step`).
pub(crate) fn replay_with(
    rec: &Recording,
    feed_truth: bool,
    mut step: impl FnMut(&TickInputs<'_>) -> JointTorqueCommand,
) -> ReplayReport {
    let js = index_by(&rec.joint_states, |m| m.step);
    let cf = index_by(&rec.tip_wrenches, |m| m.step);
    let est = index_by(&rec.heart_estimates, |m| m.stamp().seq);
    let con = index_by(&rec.console_commands, |m| m.stamp().seq);
    let truth = index_by(&rec.heart_truth, |m| m.stamp().capture_ns);
    let mut r = ReplayReport {
        file: String::new(),
        controller: String::new(),
        recorded_controller: rec.meta.controller.clone(),
        heart_input: rec.meta.heart_input.name(),
        desired_force: rec.meta.desired_force.name(),
        commands: rec.torque_commands.len(),
        replayed: 0,
        identical: 0,
        max_abs_diff_nm: [0.0; 5],
        first_differing_step: None,
        missing_tick: 0,
        missing_estimate: 0,
        missing_console: 0,
        missing_truth: 0,
        channels: std::collections::BTreeMap::new(),
    };
    for cmd in &rec.torque_commands {
        let differs = |r: &mut ReplayReport| {
            r.first_differing_step.get_or_insert(cmd.answers_step);
        };
        let (Some(js), Some(cf)) = (js.get(&cmd.answers_step), cf.get(&cmd.answers_step)) else {
            r.missing_tick += 1;
            differs(&mut r);
            continue;
        };
        let estimate = match cmd.heart_seq {
            0 => None,
            s => {
                let e = est.get(&s).copied();
                r.missing_estimate += usize::from(e.is_none());
                e
            }
        };
        let console = match cmd.console_seq {
            0 => None,
            s => {
                let c = con.get(&s).copied();
                r.missing_console += usize::from(c.is_none());
                c
            }
        };
        let truth = if feed_truth {
            let t = truth.get(&js.stamp.capture_ns).copied();
            r.missing_truth += usize::from(t.is_none());
            t
        } else {
            None
        };
        let out = step(&TickInputs {
            js,
            cf,
            truth,
            estimate,
            console,
        });
        r.replayed += 1;
        let mut same = true;
        for (j, (a, b)) in out.tau_nm.iter().zip(&cmd.tau_nm).enumerate() {
            same &= a.to_bits() == b.to_bits();
            let d = (a - b).abs();
            if d > r.max_abs_diff_nm[j] || d.is_nan() {
                r.max_abs_diff_nm[j] = d;
            }
        }
        if same {
            r.identical += 1;
        } else {
            differs(&mut r);
        }
    }
    r
}

/// The scenario of the recorded session, with `law` chosen.
fn scenario_of(rec: &Recording, law: &str) -> Result<Scenario> {
    let meta = &rec.meta;
    let mut scenario = Scenario::load(&meta.scenario)
        .with_context(|| format!("the recorded scenario {}", meta.scenario))?;
    if let Some(d) = meta.duration_s {
        scenario.duration_s = d;
    }
    if let Some(h) = &meta.heart {
        scenario.heart.source = h.clone();
    }
    scenario.controller.law = law.to_owned();
    scenario.validate("the recorded session")?;
    Ok(scenario)
}

pub fn run(args: Args) -> Result<()> {
    let rec = if args.recover {
        let (rec, r) = Recording::read_recovered(&args.file)?;
        eprintln!(
            "{}: recovered {} messages in {} chunks, {} bytes read, {} discarded{}",
            args.file.display(),
            r.messages_read,
            r.chunks_read,
            r.bytes_read,
            r.bytes_discarded,
            r.reason
                .map_or(" (complete)".to_owned(), |why| format!(" ({why})"))
        );
        rec
    } else {
        Recording::read(&args.file)?
    };
    let law = args.controller.as_ref().unwrap_or(&rec.meta.controller);
    if LawKind::from_name(law).is_none() {
        bail!("--controller {law}: unknown (kb-dob, paper, paper-eq11, elastic, pi)");
    }
    let scenario = scenario_of(&rec, law)?;
    let robot = D2m2::default_model().context("robot model")?;
    let feed = match rec.meta.heart_input {
        RecordedHeartFeed::Estimate => HeartFeed::Estimate,
        RecordedHeartFeed::Truth => HeartFeed::Truth,
        RecordedHeartFeed::None => HeartFeed::None,
    };
    let desired = match rec.meta.desired_force {
        RecordedDesiredForce::Console => DesiredForce::Console,
        RecordedDesiredForce::Scenario => DesiredForce::Scenario,
    };
    let mut ctl = ControlLoop::new(&scenario, &robot, feed, desired, rec.meta.blend_s)?;
    let mut report = replay_with(&rec, feed == HeartFeed::Truth, |inputs| {
        ctl.step(inputs).command
    });
    report.file = args.file.display().to_string();
    report.controller = law.clone();
    report.channels = beatforce_ipc::Channel::ALL
        .iter()
        .map(|c| (c.name().to_owned(), rec.count(*c)))
        .collect();
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        print!("{}", table(&report));
    }
    Ok(())
}

fn table(r: &ReplayReport) -> String {
    use std::fmt::Write as _;
    let mut s = String::new();
    let _ = writeln!(s, "replay of {}", r.file);
    let _ = writeln!(
        s,
        "  controller {} (recorded {}), heart input {}, desired force {}",
        r.controller, r.recorded_controller, r.heart_input, r.desired_force
    );
    let _ = writeln!(s, "  commands recorded      {}", r.commands);
    let _ = writeln!(s, "  commands replayed      {}", r.replayed);
    let _ = writeln!(s, "  identical (bitwise τ)  {}", r.identical);
    let _ = writeln!(
        s,
        "  first differing step   {}",
        r.first_differing_step
            .map_or_else(|| "none".to_owned(), |n| n.to_string())
    );
    let _ = writeln!(s, "  max |Δτ| per joint, N·m");
    let _ = writeln!(
        s,
        "    {:>11} {:>11} {:>11} {:>11} {:>11}",
        "j1", "j2", "j3", "j4", "j5"
    );
    let d = r.max_abs_diff_nm;
    let _ = writeln!(
        s,
        "    {:>11.3e} {:>11.3e} {:>11.3e} {:>11.3e} {:>11.3e}",
        d[0], d[1], d[2], d[3], d[4]
    );
    let _ = writeln!(s, "  messages in the file per channel");
    for (name, n) in &r.channels {
        let _ = writeln!(s, "    {name:<28} {n:>8}");
    }
    if r.missing_tick + r.missing_estimate + r.missing_console + r.missing_truth > 0 {
        let _ = writeln!(
            s,
            "  missing inputs: tick {}, estimate {}, console {}, truth {}",
            r.missing_tick, r.missing_estimate, r.missing_console, r.missing_truth
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use beatforce_ipc::{
        ConsoleCommand, HeartEstimate, HeartTruth, JointState, ModeRequest, TipWrench,
    };
    use beatforce_recording::SessionMeta;

    fn seqd<T: Message>(mut m: T, seq: u64) -> T {
        m.set_seq(seq);
        m
    }

    /// A deterministic stand-in for the control step: τ from every input,
    /// so a wrong match shows as a difference.
    fn fake_step(i: &TickInputs<'_>) -> JointTorqueCommand {
        let e = i.estimate.map_or(0.0, |e| e.x_m[0]);
        let c = i.console.map_or(0.0, |c| c.desired_force_n[2]);
        let t = i.truth.map_or(0.0, |t| t.x_m[1]);
        let tau = [
            i.js.q_rad[0] * 10.0,
            i.cf.force_n[2],
            e * 1e3,
            c,
            t * 1e3 + 1.0 / 3.0,
        ];
        JointTorqueCommand::new(i.js.stamp.capture_ns, i.js.step, tau).with_inputs(
            i.estimate.map_or(0, |e| e.stamp.seq),
            i.console.map_or(0, |c| c.stamp.seq),
        )
    }

    /// Ticks 0..n; the estimator and console publish every other tick (seq
    /// numbers offset from the step), commands name what they used.
    fn synthetic(n: u64, truth: bool) -> Recording {
        let mut rec = Recording {
            meta: SessionMeta {
                heart_input: if truth {
                    RecordedHeartFeed::Truth
                } else {
                    RecordedHeartFeed::Estimate
                },
                ..SessionMeta::example()
            },
            ..Recording::default()
        };
        for k in 0..n {
            let ns = 700_000 * k;
            let x = 0.001 * k as f64 + 1e-9 / 7.0;
            rec.joint_states
                .push(seqd(JointState::new(ns, k, [x; 5], [0.0; 5]), k + 1));
            rec.tip_wrenches
                .push(seqd(TipWrench::new(ns, k, [0.0, 0.0, x * 2.0]), k + 1));
            rec.heart_truth.push(seqd(
                HeartTruth::new(ns, [0.0, x * 0.5, 0.0], [0.0; 3], [0.0; 3]),
                k + 1,
            ));
            if k % 2 == 0 {
                rec.heart_estimates.push(seqd(
                    HeartEstimate::new(ns, [x * 0.1; 3], [0.0; 3], [0.0; 3], 1e-3, 0, true, false),
                    k / 2 + 100,
                ));
                rec.console_commands.push(seqd(
                    ConsoleCommand::new(
                        ns,
                        [0.0; 3],
                        [0.0, 0.0, 1.0 + x],
                        ModeRequest::Force,
                        true,
                        false,
                    ),
                    k / 2 + 500,
                ));
            }
        }
        // The controller's view: the newest estimate and console command.
        for k in 0..n {
            let e = rec.heart_estimates[(k / 2) as usize];
            let c = rec.console_commands[(k / 2) as usize];
            let inputs = TickInputs {
                js: &rec.joint_states[k as usize],
                cf: &rec.tip_wrenches[k as usize],
                truth: truth.then_some(&rec.heart_truth[k as usize]),
                estimate: Some(&e),
                console: Some(&c),
            };
            let cmd = seqd(fake_step(&inputs), k + 1);
            rec.torque_commands.push(cmd);
        }
        rec
    }

    #[test]
    fn every_command_is_matched_with_the_inputs_it_names() {
        for truth in [false, true] {
            let rec = synthetic(40, truth);
            let r = replay_with(&rec, truth, fake_step);
            assert_eq!((r.commands, r.replayed, r.identical), (40, 40, 40));
            assert_eq!(r.first_differing_step, None);
            assert_eq!(r.max_abs_diff_nm, [0.0; 5]);
            assert_eq!(
                (
                    r.missing_tick,
                    r.missing_estimate,
                    r.missing_console,
                    r.missing_truth
                ),
                (0, 0, 0, 0)
            );
        }
    }

    #[test]
    fn differences_and_missing_inputs_are_reported() {
        let mut rec = synthetic(40, false);
        rec.torque_commands[17].tau_nm[3] += 0.25;
        rec.torque_commands[30].tau_nm[0] = -rec.torque_commands[30].tau_nm[0];
        let r = replay_with(&rec, false, fake_step);
        assert_eq!(r.first_differing_step, Some(17));
        assert_eq!(r.identical, 38);
        assert_eq!(r.max_abs_diff_nm[3], 0.25);
        assert!(r.max_abs_diff_nm[0] > 0.0);

        // An estimate lost: that command differs (fed without it), the
        // next one (same estimate) too; a tick lost: its command is skipped.
        let mut rec = synthetic(40, false);
        rec.heart_estimates.remove(5); // ticks 10 and 11
        rec.joint_states.remove(20);
        let r = replay_with(&rec, false, fake_step);
        assert_eq!(r.missing_estimate, 2);
        assert_eq!(r.missing_tick, 1);
        assert_eq!(r.replayed, 39);
        assert_eq!(r.identical, 37);
        assert_eq!(r.first_differing_step, Some(10));

        // Truth fed, but none recorded at tick 3's stamp.
        let mut rec = synthetic(10, true);
        rec.heart_truth.remove(3);
        let r = replay_with(&rec, true, fake_step);
        assert_eq!(r.missing_truth, 1);
        assert_eq!(r.first_differing_step, Some(3));
    }

    /// A fresh control loop of `rec`'s session (its law and blend), fed the
    /// heart estimate and the console's desired force.
    fn console_estimate_loop(rec: &Recording) -> ControlLoop {
        let scenario = scenario_of(rec, &rec.meta.controller).unwrap();
        let robot = D2m2::default_model().unwrap();
        ControlLoop::new(
            &scenario,
            &robot,
            HeartFeed::Estimate,
            DesiredForce::Console,
            rec.meta.blend_s,
        )
        .unwrap()
    }

    /// The synthetic ticks with the commands the real loop computes on them.
    fn recorded_by_the_real_loop(n: u64) -> Recording {
        let mut rec = synthetic(n, false);
        let mut ctl = console_estimate_loop(&rec);
        for k in 0..n as usize {
            let e = rec.heart_estimates[k / 2];
            let c = rec.console_commands[k / 2];
            let out = ctl.step(&TickInputs {
                js: &rec.joint_states[k],
                cf: &rec.tip_wrenches[k],
                truth: None,
                estimate: Some(&e),
                console: Some(&c),
            });
            rec.torque_commands[k] = seqd(out.command, k as u64 + 1);
        }
        rec
    }

    #[test]
    fn the_real_control_loop_replays_its_own_commands_bit_exactly() {
        let rec = recorded_by_the_real_loop(300);
        let mut fresh = console_estimate_loop(&rec);
        let r = replay_with(&rec, false, |i| fresh.step(i).command);
        assert_eq!((r.replayed, r.identical), (300, 300));
        assert_eq!(r.first_differing_step, None);
        assert!(table(&r).contains("identical (bitwise τ)  300"));
    }

    #[test]
    fn replays_a_file_and_refuses_a_truncated_one() {
        use beatforce_ipc::Channel;
        let rec = recorded_by_the_real_loop(100);
        let path = std::env::temp_dir().join(format!("bf-replay-{}.mcap", std::process::id()));
        let mut w = beatforce_recording::RecordingWriter::create(&path, &rec.meta).unwrap();
        for m in &rec.joint_states {
            w.write(Channel::D2m2MeasuredJs, m).unwrap();
        }
        for m in &rec.tip_wrenches {
            w.write(Channel::D2m2MeasuredCf, m).unwrap();
        }
        for m in &rec.heart_estimates {
            w.write(Channel::HeartEstimate, m).unwrap();
        }
        for m in &rec.console_commands {
            w.write(Channel::ConsoleSetpointCp, m).unwrap();
        }
        for m in &rec.torque_commands {
            w.write(Channel::D2m2ServoJf, m).unwrap();
        }
        w.finish().unwrap();
        let args = |controller: Option<&str>| Args {
            file: path.clone(),
            controller: controller.map(str::to_owned),
            json: true,
            recover: false,
        };
        run(args(None)).unwrap();
        run(args(Some("pi"))).unwrap();
        let e = run(args(Some("magic"))).unwrap_err().to_string();
        assert!(e.contains("--controller magic: unknown"), "{e}");
        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
        let e = beatforce_app::one_line(&run(args(None)).unwrap_err());
        assert!(e.contains(&path.display().to_string()), "{e}");
        // --recover reads what the cut left.
        run(Args {
            recover: true,
            ..args(None)
        })
        .unwrap();
        let _ = std::fs::remove_file(&path);
    }
}
