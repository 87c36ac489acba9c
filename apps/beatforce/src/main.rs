//! `beatforce`: the user-facing command line of the beatforce system.
//!
//! Each subcommand is a thin shell over the libraries in `libs/`: it reads
//! files and flags, validates them, calls the science, and prints a table or
//! exactly one JSON object. Every failure is one line on stderr and exit
//! status 2; nothing partial is written to stdout.

mod bench_cmd;
mod bench_ipc;
mod bench_loop;
mod faults_cmd;
mod heart_cmd;
mod heart_estimate_cmd;
mod identify_cmd;
mod plot;
mod relaxation_cmd;
mod replay_cmd;
mod session_cmd;
mod simulate_cmd;
mod stability_cmd;
mod sweep_cmd;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// beatforce: force control on the beating heart with the D2M2 robot.
///
/// Exit status: 0 on success, 2 on bad input (files, flags) or any other
/// failure, with a one-line message on stderr.
#[derive(Parser)]
#[command(name = "beatforce", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Identify the four tissue models on a relaxation test and pick the best
    /// by cross-validation on a second experiment.
    Identify(identify_cmd::Args),
    /// Simulate the closed loop: the D2M2 pressing on beating-heart tissue
    /// under a force-control law (the paper's Section IV study).
    Simulate(simulate_cmd::Args),
    /// Stability of every law's linearised closed loop over a box of tissue
    /// model errors (eigenvalues on a grid, corners included).
    Stability(stability_cmd::Args),
    /// Relaxation-test data: generate synthetic experiments.
    #[command(subcommand)]
    Relaxation(relaxation_cmd::Command),
    /// Run a complete console session: every process (driver, tracker,
    /// estimator, controller, console, recorder) as its own OS process over
    /// iceoryx2, supervised, recorded to MCAP.
    Session(session_cmd::Args),
    /// Heart-motion recordings: synthesise, convert CSV and MCAP.
    #[command(subcommand)]
    Heart(heart_cmd::Command),
    /// Re-run a recorded session's control step on its recorded inputs and
    /// compare the torques with the recorded ones (bitwise).
    Replay(replay_cmd::Args),
    /// Fault injection on real sessions: kill, freeze or impersonate each
    /// process in turn, overload the CPU, and check that the safety limits
    /// held (true force, reaction time, lost samples, files).
    Faults(faults_cmd::Args),
    /// Performance measurements (docs/PERFORMANCE.md): message latency
    /// between processes over iceoryx2, Unix domain sockets and UDP; the
    /// real-time session's control loop.
    #[command(subcommand)]
    Bench(bench_cmd::Command),
    /// Monte-Carlo robustness study: thousands of runs of a scenario over
    /// tissue, model mismatch, noise, latency and heart motions, in
    /// parallel, resumable, to CSV and a heat map.
    Sweep(sweep_cmd::Args),
}

fn main() -> ExitCode {
    // A closed pipe (`beatforce ... | head`) ends the process quietly, as for
    // any Unix filter, instead of panicking inside `println!`.
    // SAFETY: restoring the default disposition of SIGPIPE before any thread
    // exists has no memory-safety implications.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let cli = match beatforce_app::parse_args::<Cli>() {
        Ok(cli) => cli,
        Err(code) => return code,
    };
    let result = match cli.command {
        Command::Identify(args) => identify_cmd::run(args),
        Command::Relaxation(cmd) => relaxation_cmd::run(cmd),
        Command::Simulate(args) => simulate_cmd::run(args),
        Command::Stability(args) => stability_cmd::run(args),
        Command::Heart(cmd) => heart_cmd::run(cmd),
        Command::Replay(args) => replay_cmd::run(args),
        Command::Session(args) => session_cmd::run(args),
        Command::Faults(args) => faults_cmd::run(args),
        Command::Bench(cmd) => bench_cmd::run(cmd),
        Command::Sweep(args) => sweep_cmd::run(args),
    };
    beatforce_app::finish("beatforce", result)
}
