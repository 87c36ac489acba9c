//! The one JSON line every session process prints on stdout at exit.

use beatforce_ipc::{Channel, ReceiveStats};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Receive counters of one channel.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct ChannelCounts {
    /// Samples that passed validation.
    pub accepted: u64,
    /// Samples rejected (all reasons).
    pub rejected: u64,
    /// Samples lost (sequence gaps: overwritten or never delivered).
    pub lost: u64,
}

impl From<ReceiveStats> for ChannelCounts {
    fn from(s: ReceiveStats) -> Self {
        Self {
            accepted: s.accepted,
            rejected: s.rejects.total(),
            lost: s.lost,
        }
    }
}

/// What a process did, printed as one JSON line on stdout when it exits:
/// `beatforce session` merges these into its summary.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ProcessReport {
    /// The process name (`d2m2-driver`, …).
    pub process: String,
    /// Its pid.
    pub pid: u32,
    /// Samples sent per channel name.
    pub published: BTreeMap<String, u64>,
    /// Receive counters per channel name.
    pub received: BTreeMap<String, ChannelCounts>,
    /// Whether it stopped on SIGINT/SIGTERM (rather than at the session's end).
    pub interrupted: bool,
    /// Process-specific figures (the driver's timing, the recorder's file, …).
    #[serde(default, skip_serializing_if = "serde_json::Value::is_null")]
    pub details: serde_json::Value,
}

impl ProcessReport {
    /// An empty report of `process` (this pid).
    pub fn new(process: &str) -> Self {
        Self {
            process: process.to_owned(),
            pid: std::process::id(),
            ..Self::default()
        }
    }

    /// Records `sent` samples on `channel`.
    pub fn published(&mut self, channel: Channel, sent: u64) -> &mut Self {
        self.published.insert(channel.name().to_owned(), sent);
        self
    }

    /// Records the receive counters of `channel`.
    pub fn received(&mut self, channel: Channel, stats: ReceiveStats) -> &mut Self {
        self.received
            .insert(channel.name().to_owned(), stats.into());
        self
    }

    /// Prints the report as one line on stdout.
    pub fn print(&self) -> anyhow::Result<()> {
        println!("{}", serde_json::to_string(self)?);
        Ok(())
    }
}

/// A console task's metrics as JSON, the same object in `beatforce simulate
/// --json` (`contact`) and in the driver's report (`details.contact`):
/// `normal_force_rms_n, tangential_tracking_rms_mm, peak_force_n,
/// peak_force_rate_n_s, max_torque_step_nm, contact_ticks, observed_ticks,
/// transitions: [[t_s, mode], …], transitions_dropped`.
pub fn contact_json(c: &beatforce_sim::ContactMetrics) -> serde_json::Value {
    let transitions: Vec<(f64, &'static str)> =
        c.transitions.iter().map(|(t, m)| (*t, m.name())).collect();
    serde_json::json!({
        "normal_force_rms_n": c.normal_force_rms_n,
        "tangential_tracking_rms_mm": c.tangential_tracking_rms_mm,
        "peak_force_n": c.peak_force_n,
        "peak_force_rate_n_s": c.peak_force_rate_n_s,
        "max_torque_step_nm": c.max_torque_step_nm,
        "contact_ticks": c.contact_ticks,
        "observed_ticks": c.observed_ticks,
        "transitions": transitions,
        "transitions_dropped": c.transitions_dropped,
    })
}
