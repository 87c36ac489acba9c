//! Every channel of the system, in one place: name, payload type, service
//! settings, validation bounds.
//!
//! Names follow CRTK (`measured_js` joint state, `measured_cf` Cartesian
//! force, `servo_jf` joint effort command, `measured_cp` Cartesian position,
//! `setpoint_cp`, `operating_state`) under a per-device prefix. The heart
//! estimate is `heart/estimate`: it is neither a measurement nor a setpoint
//! (CRTK has no word for a prediction), and a name of its own keeps it apart
//! from the ground truth `heart/measured_cp`, which only the simulated plant
//! and the recorder may use.
//!
//! Each channel is two iceoryx2 services of the same name: a
//! publish-subscribe service carrying the payload and an event service the
//! publisher notifies after every send (the wake-up; see the crate docs).
//!
//! | channel | payload | from → to | period | history | max / default buffer | deadline |
//! |---|---|---|---|---|---|---|
//! | `d2m2/measured_js` | [`JointState`] | driver → controller, estimator, recorder | 0.7 ms | 0 | 512 / 1 | 5 ms |
//! | `d2m2/measured_cf` | [`TipWrench`] | driver → controller, recorder | 0.7 ms | 0 | 512 / 1 | 5 ms |
//! | `d2m2/servo_jf` | [`JointTorqueCommand`] | controller → driver, recorder | 0.7 ms | 0 | 512 / 1 | 5 ms |
//! | `davinci/measured_cp` | [`TrackingSample`] | tracker → estimator, recorder | ~17 ms | 0 | 64 / 8 | 250 ms |
//! | `davinci/operating_state` | [`TrackerStatus`] | tracker → estimator, recorder | 0.7 ms (one per driver tick) | 0 | 512 / 8 | 5 ms |
//! | `heart/measured_cp` | [`HeartTruth`] | simulated plant → tracker emulation, recorder | 0.7 ms | 0 | 512 / 1 | 5 ms |
//! | `heart/estimate` | [`HeartEstimate`] | estimator → controller, recorder | 0.7 ms | 0 | 512 / 1 | 5 ms |
//! | `console/setpoint_cp` | [`ConsoleCommand`] | console → controller, recorder | 1 ms | 0 | 512 / 1 | 50 ms |
//! | `controller/operating_state` | [`ControllerState`] | controller → console, recorder | 1 ms | 1 | 512 / 1 | 100 ms |
//! | `<process>/heartbeat` | [`Heartbeat`] | each process → monitors | 100 ms | 1 | 16 / 4 | 500 ms |
//!
//! Every channel: safe overflow on, 1 publisher, 6 subscribers (8 on
//! heartbeats), 12 nodes. `<process>` is a [`ProcessKind::name`]
//! (`d2m2_driver`, `davinci_tracker`, `heart_estimator`, `force_controller`,
//! `console`, `recorder`).
//!
//! # Settings (all channels)
//!
//! * **Safe overflow on.** A full subscriber buffer drops its *oldest*
//!   sample: control consumers always get the newest value and a publisher
//!   never blocks. The alternative for a recorder — overflow off with
//!   `RetryUntilDelivered` — would let a slow recorder stall the
//!   force-control loop (the setting is per service, so it would apply to
//!   every subscriber); and overflow off with `DiscardData` would keep the
//!   *old* sample in a control consumer's one-slot buffer and drop the new
//!   one. So the recorder instead asks for the largest buffer
//!   ([`ChannelSettings::subscriber_max_buffer_size`], at least 350 ms of
//!   data on the fast channels) and drains it at its wake-up period (≤ 100
//!   ms); a sample lost anyway shows as a sequence gap in
//!   [`crate::ReceiveStats::lost`] — counted, never silent.
//! * **One publisher** per channel: one writer of torques, one of estimates,
//!   one console. A second publisher fails with
//!   [`crate::CreateError::ChannelBusy`]. A crashed publisher's slot is freed
//!   when its dead node is cleaned up, which iceoryx2 does when any node of
//!   the session is created (so a restarted process reclaims it).
//! * **History 0** on streaming channels: a late subscriber must not start
//!   on an old value. 1 on `controller/operating_state` and heartbeats so a
//!   late console or monitor sees the current state at once (still subject
//!   to the deadline check).
//! * **Default subscriber buffer 1** (latest value) on control-path
//!   channels; 8 on tracking (the estimator wants every measurement).
//!
//! The publisher's data segment holds
//! `max_subscribers × (max_buffer + borrowed) + history + loans` samples:
//! 6 × 514 + 2 ≈ 3 100 samples ≈ 0.5 MB for a 112-byte payload.

use crate::bounds::Bounds;
use crate::messages::{
    ConsoleCommand, ControllerState, HeartEstimate, HeartTruth, Heartbeat, JointState,
    JointTorqueCommand, Message, ProcessKind, TipWrench, TrackerStatus, TrackingSample,
};

/// A channel of the system.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Channel {
    /// `d2m2/measured_js`: [`JointState`], robot → controller (lockstep tick).
    D2m2MeasuredJs,
    /// `d2m2/measured_cf`: [`TipWrench`], robot force sensor → controller.
    D2m2MeasuredCf,
    /// `d2m2/servo_jf`: [`JointTorqueCommand`], controller → robot.
    D2m2ServoJf,
    /// `davinci/measured_cp`: [`TrackingSample`], tracker → estimator.
    DavinciMeasuredCp,
    /// `davinci/operating_state`: [`TrackerStatus`], one per driver tick the
    /// tracker processed (the estimator's lockstep barrier).
    DavinciOperatingState,
    /// `heart/measured_cp`: [`HeartTruth`], simulated plant's ground truth.
    HeartMeasuredCp,
    /// `heart/estimate`: [`HeartEstimate`], estimator → controller.
    HeartEstimate,
    /// `console/setpoint_cp`: [`ConsoleCommand`], console → controller.
    ConsoleSetpointCp,
    /// `controller/operating_state`: [`ControllerState`], controller → console.
    ControllerOperatingState,
    /// `<process>/heartbeat`: [`Heartbeat`] of one process.
    Heartbeat(ProcessKind),
}

/// iceoryx2 service settings of a channel (see the module docs for why).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ChannelSettings {
    /// Publishers at once.
    pub max_publishers: usize,
    /// Subscribers at once.
    pub max_subscribers: usize,
    /// Nodes (≈ processes, one per thread that opens a session) at once.
    pub max_nodes: usize,
    /// Samples a late subscriber receives on connecting.
    pub history_size: usize,
    /// The largest buffer a subscriber may ask for (the recorder's).
    pub subscriber_max_buffer_size: usize,
    /// Samples a subscriber may hold at once (we copy out at once: 2).
    pub subscriber_max_borrowed_samples: usize,
    /// The buffer of a subscriber that asks for none.
    pub default_buffer_size: usize,
    /// Drop the oldest sample when a buffer is full (always true, see docs).
    pub safe_overflow: bool,
    /// Nominal publishing period, ns (documentation; buffer sizing).
    pub nominal_period_ns: u64,
}

const FAST: ChannelSettings = ChannelSettings {
    max_publishers: 1,
    max_subscribers: 6,
    max_nodes: 12,
    history_size: 0,
    subscriber_max_buffer_size: 512,
    subscriber_max_borrowed_samples: 2,
    default_buffer_size: 1,
    safe_overflow: true,
    nominal_period_ns: 700_000,
};

impl Channel {
    /// Every channel, heartbeats included.
    pub const ALL: [Channel; 15] = [
        Channel::D2m2MeasuredJs,
        Channel::D2m2MeasuredCf,
        Channel::D2m2ServoJf,
        Channel::DavinciMeasuredCp,
        Channel::DavinciOperatingState,
        Channel::HeartMeasuredCp,
        Channel::HeartEstimate,
        Channel::ConsoleSetpointCp,
        Channel::ControllerOperatingState,
        Channel::Heartbeat(ProcessKind::D2m2Driver),
        Channel::Heartbeat(ProcessKind::DavinciTracker),
        Channel::Heartbeat(ProcessKind::HeartEstimator),
        Channel::Heartbeat(ProcessKind::ForceController),
        Channel::Heartbeat(ProcessKind::Console),
        Channel::Heartbeat(ProcessKind::Recorder),
    ];

    /// The service name.
    pub const fn name(self) -> &'static str {
        match self {
            Channel::D2m2MeasuredJs => "d2m2/measured_js",
            Channel::D2m2MeasuredCf => "d2m2/measured_cf",
            Channel::D2m2ServoJf => "d2m2/servo_jf",
            Channel::DavinciMeasuredCp => "davinci/measured_cp",
            Channel::DavinciOperatingState => "davinci/operating_state",
            Channel::HeartMeasuredCp => "heart/measured_cp",
            Channel::HeartEstimate => "heart/estimate",
            Channel::ConsoleSetpointCp => "console/setpoint_cp",
            Channel::ControllerOperatingState => "controller/operating_state",
            Channel::Heartbeat(k) => match k {
                ProcessKind::D2m2Driver => "d2m2_driver/heartbeat",
                ProcessKind::DavinciTracker => "davinci_tracker/heartbeat",
                ProcessKind::HeartEstimator => "heart_estimator/heartbeat",
                ProcessKind::ForceController => "force_controller/heartbeat",
                ProcessKind::Console => "console/heartbeat",
                ProcessKind::Recorder => "recorder/heartbeat",
            },
        }
    }

    /// The wire name of the payload type.
    pub const fn payload_type_name(self) -> &'static str {
        match self {
            Channel::D2m2MeasuredJs => JointState::TYPE_NAME,
            Channel::D2m2MeasuredCf => TipWrench::TYPE_NAME,
            Channel::D2m2ServoJf => JointTorqueCommand::TYPE_NAME,
            Channel::DavinciMeasuredCp => TrackingSample::TYPE_NAME,
            Channel::DavinciOperatingState => TrackerStatus::TYPE_NAME,
            Channel::HeartMeasuredCp => HeartTruth::TYPE_NAME,
            Channel::HeartEstimate => HeartEstimate::TYPE_NAME,
            Channel::ConsoleSetpointCp => ConsoleCommand::TYPE_NAME,
            Channel::ControllerOperatingState => ControllerState::TYPE_NAME,
            Channel::Heartbeat(_) => Heartbeat::TYPE_NAME,
        }
    }

    /// The service settings.
    pub const fn settings(self) -> ChannelSettings {
        match self {
            Channel::D2m2MeasuredJs
            | Channel::D2m2MeasuredCf
            | Channel::D2m2ServoJf
            | Channel::HeartMeasuredCp
            | Channel::HeartEstimate => FAST,
            Channel::DavinciOperatingState => ChannelSettings {
                default_buffer_size: 8,
                ..FAST
            },
            Channel::DavinciMeasuredCp => ChannelSettings {
                subscriber_max_buffer_size: 64,
                default_buffer_size: 8,
                nominal_period_ns: 16_666_667,
                ..FAST
            },
            Channel::ConsoleSetpointCp => ChannelSettings {
                nominal_period_ns: 1_000_000,
                ..FAST
            },
            Channel::ControllerOperatingState => ChannelSettings {
                history_size: 1,
                nominal_period_ns: 1_000_000,
                ..FAST
            },
            Channel::Heartbeat(_) => ChannelSettings {
                max_subscribers: 8,
                history_size: 1,
                subscriber_max_buffer_size: 16,
                default_buffer_size: 4,
                nominal_period_ns: 100_000_000,
                ..FAST
            },
        }
    }

    /// The default validation bounds; the deadline (`max_age_ns`) is chosen
    /// per channel: 5 ms (7 ticks) on the 1.4 kHz control path, 250 ms on
    /// tracking (whose capture time already lags by the tracking latency),
    /// 50 ms on console commands (the deadman must act fast), 100 ms on
    /// controller state, 500 ms on heartbeats (5 periods).
    pub fn bounds(self) -> Bounds {
        let b = Bounds::default();
        match self {
            Channel::D2m2MeasuredJs
            | Channel::D2m2MeasuredCf
            | Channel::D2m2ServoJf
            | Channel::HeartMeasuredCp
            | Channel::HeartEstimate
            | Channel::DavinciOperatingState => b.with_max_age_ns(5_000_000),
            Channel::DavinciMeasuredCp => b.with_max_age_ns(250_000_000),
            Channel::ConsoleSetpointCp => b.with_max_age_ns(50_000_000),
            Channel::ControllerOperatingState => b.with_max_age_ns(100_000_000),
            Channel::Heartbeat(_) => b.with_max_age_ns(500_000_000),
        }
    }
}

impl core::fmt::Display for Channel {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_unique_and_well_formed() {
        let mut names: Vec<&str> = Channel::ALL.iter().map(|c| c.name()).collect();
        for n in &names {
            let (dev, topic) = n.split_once('/').expect("device/topic");
            for part in [dev, topic] {
                assert!(!part.is_empty());
                assert!(
                    part.bytes()
                        .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'_'),
                    "{n}"
                );
            }
        }
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), Channel::ALL.len());
        for k in ProcessKind::ALL {
            assert_eq!(
                Channel::Heartbeat(*k).name(),
                format!("{}/heartbeat", k.name())
            );
        }
    }

    #[test]
    fn settings_are_consistent() {
        for c in Channel::ALL {
            let s = c.settings();
            assert!(s.safe_overflow);
            assert!(
                s.default_buffer_size >= 1 && s.default_buffer_size <= s.subscriber_max_buffer_size
            );
            assert!(s.history_size <= s.subscriber_max_buffer_size);
            assert!(s.max_publishers >= 1 && s.max_subscribers >= 2 && s.max_nodes >= 2);
            assert_eq!(c.bounds().validate(), Ok(()));
            // The recorder's buffer covers 100 ms of wake-up period with margin.
            let covered_ns = s.subscriber_max_buffer_size as u64 * s.nominal_period_ns;
            assert!(covered_ns >= 300_000_000, "{c}: {covered_ns} ns");
        }
    }
}
