//! `beatforce bench`: performance measurements of the running system, each
//! printed as a table or exactly one JSON object (`docs/PERFORMANCE.md`).

use anyhow::Result;
use clap::Subcommand;

use crate::bench_ipc;
use crate::bench_loop;

#[derive(Subcommand)]
pub enum Command {
    /// One-way message latency between two processes over iceoryx2 (as the
    /// product uses it), Unix domain sockets and localhost UDP: blocking and
    /// polling receivers, a payload sweep (64 B to 4 MiB) and a fan-out to
    /// three subscribers; p50, p99, p99.9, max and the ratios to iceoryx2.
    Ipc(bench_ipc::Args),
    /// The whole real-time session at 1428.6 Hz (the paper's 0.7 ms), 2 kHz
    /// and 4 kHz: achieved control period, deadline misses, latency and the
    /// CPU time of every process.
    Loop(bench_loop::Args),
    /// The receiving process of `bench ipc` (started by it, not by hand).
    #[command(hide = true)]
    IpcPeer(bench_ipc::PeerArgs),
}

pub fn run(cmd: Command) -> Result<()> {
    match cmd {
        Command::Ipc(args) => bench_ipc::run(args),
        Command::Loop(args) => bench_loop::run(args),
        Command::IpcPeer(args) => bench_ipc::run_peer(args),
    }
}
