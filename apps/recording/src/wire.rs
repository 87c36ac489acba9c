//! The JSON form of each message type and its JSON Schema.

use beatforce_ipc::{
    ConsoleCommand, ControllerState, HeartEstimate, HeartTruth, Heartbeat, JointState,
    JointTorqueCommand, Message, Stamp, TipWrench, TrackerStatus, TrackingSample,
};
use serde_json::{Value, json};

/// A message type this format records: its JSON encoding and schema.
pub trait Recorded: Message {
    /// The MCAP schema name, `beatforce.<Type>`.
    const SCHEMA_NAME: &'static str;
    /// The JSON Schema of one message (draft 2020-12 subset Foxglove reads).
    fn json_schema() -> String;
    /// Appends the JSON object to `out`.
    fn encode(&self, out: &mut Vec<u8>) -> serde_json::Result<()>;
    /// Parses one JSON object (unknown or missing fields are errors; `_pad`
    /// bytes are zero).
    fn decode(bytes: &[u8]) -> serde_json::Result<Self>;
    /// The message as recorded: itself, except that an invalid tracking
    /// sample's position (not used, possibly not finite, which JSON cannot
    /// carry) is recorded as zeros.
    fn normalized(&self) -> Self {
        *self
    }
}

/// The JSON Schema of one field type.
trait Field {
    fn schema(description: &str) -> Value;
}

macro_rules! integer_field {
    ($($t:ty),*) => {$(
        impl Field for $t {
            fn schema(description: &str) -> Value {
                json!({"type": "integer", "minimum": 0, "maximum": <$t>::MAX, "description": description})
            }
        }
    )*};
}
integer_field!(u64, u32, u8);

impl Field for f64 {
    fn schema(description: &str) -> Value {
        json!({"type": "number", "description": description})
    }
}

impl<const N: usize> Field for [f64; N] {
    fn schema(description: &str) -> Value {
        json!({
            "type": "array",
            "items": {"type": "number"},
            "minItems": N,
            "maxItems": N,
            "description": description,
        })
    }
}

macro_rules! recorded {
    (
        $t:ident, $m:ident, $doc:literal,
        { $($f:ident : $ft:ty => $desc:literal),* $(,)? }
        $(, fixed { $($pf:ident : $pv:expr),* })?
        $(, normalize $norm:expr)?
    ) => {
        mod $m {
            #[derive(serde::Serialize, serde::Deserialize)]
            #[serde(deny_unknown_fields)]
            pub(super) struct Wire {
                pub capture_ns: u64,
                pub seq: u64,
                $(pub $f: $ft,)*
            }
        }

        impl Recorded for $t {
            const SCHEMA_NAME: &'static str = concat!("beatforce.", stringify!($t));

            fn json_schema() -> String {
                let mut props = serde_json::Map::new();
                props.insert(
                    "capture_ns".into(),
                    <u64 as Field>::schema("capture time, ns (CLOCK_MONOTONIC; simulated time in lockstep)"),
                );
                props.insert(
                    "seq".into(),
                    <u64 as Field>::schema("publisher sequence number, from 1"),
                );
                $(props.insert(stringify!($f).into(), <$ft as Field>::schema($desc));)*
                let required: Vec<&str> = vec!["capture_ns", "seq" $(, stringify!($f))*];
                json!({
                    "title": Self::SCHEMA_NAME,
                    "description": $doc,
                    "type": "object",
                    "properties": props,
                    "required": required,
                    "additionalProperties": false,
                })
                .to_string()
            }

            fn encode(&self, out: &mut Vec<u8>) -> serde_json::Result<()> {
                let w = $m::Wire {
                    capture_ns: self.stamp.capture_ns,
                    seq: self.stamp.seq,
                    $($f: self.$f,)*
                };
                serde_json::to_writer(out, &w)
            }

            fn decode(bytes: &[u8]) -> serde_json::Result<Self> {
                let w: $m::Wire = serde_json::from_slice(bytes)?;
                Ok($t {
                    stamp: Stamp { capture_ns: w.capture_ns, seq: w.seq },
                    $($f: w.$f,)*
                    $($($pf: $pv,)*)?
                })
            }

            $(
                fn normalized(&self) -> Self {
                    let f: fn(&Self) -> Self = $norm;
                    f(self)
                }
            )?
        }
    };
}

recorded!(JointState, joint_state, "Measured joint state of the D2M2 robot (d2m2/measured_js)", {
    step: u64 => "servo tick index",
    q_rad: [f64; 5] => "joint positions, rad",
    qd_rad_s: [f64; 5] => "joint velocities, rad/s",
});

recorded!(TipWrench, tip_wrench, "Measured tip force, base frame (d2m2/measured_cf)", {
    step: u64 => "tick of the joint state sampled at the same instant",
    force_n: [f64; 3] => "contact force on the tip, N",
});

recorded!(JointTorqueCommand, joint_torque_command, "Joint torque command (d2m2/servo_jf)", {
    answers_step: u64 => "the joint-state step this command answers",
    tau_nm: [f64; 5] => "joint torques, N·m",
    heart_seq: u64 => "seq of the heart estimate used (0: none)",
    console_seq: u64 => "seq of the console command used (0: none)",
});

recorded!(TrackingSample, tracking_sample, "da Vinci tracking sample of the heart surface (davinci/measured_cp)", {
    position_m: [f64; 3] => "tracked point, base frame, m",
    valid: u8 => "1: the point was found, 0: not (position zero)",
}, fixed { _pad: [0; 7] }, normalize |s: &TrackingSample| {
    let mut s = *s;
    if s.valid == 0 && !s.position_m.iter().all(|x| x.is_finite()) {
        s.position_m = [0.0; 3];
    }
    s
});

recorded!(TrackerStatus, tracker_status, "The tracker's status after one driver tick (davinci/operating_state)", {
    step: u64 => "driver tick this status closes",
    samples_sent: u64 => "samples sent so far",
    captured: u64 => "frames captured so far",
    dropped: u64 => "frames dropped so far",
});

recorded!(HeartEstimate, heart_estimate, "Heart-motion estimate (heart/estimate)", {
    x_m: [f64; 3] => "position, m",
    xd_m_s: [f64; 3] => "velocity, m/s",
    xdd_m_s2: [f64; 3] => "acceleration, m/s²",
    position_std_m: f64 => "position standard deviation, m",
    newest_measurement_age_ns: u64 => "age of the newest tracking measurement used, ns",
    heart_rate_hz: f64 => "estimated heart rate, Hz (0: not modelled)",
    converged: u8 => "1 once the estimator has converged",
    tracking_stale: u8 => "1 if tracking is stale",
}, fixed { _pad: [0; 6] });

recorded!(HeartTruth, heart_truth, "Ground-truth heart motion of the simulated plant (heart/measured_cp)", {
    x_m: [f64; 3] => "position, m",
    xd_m_s: [f64; 3] => "velocity, m/s",
    xdd_m_s2: [f64; 3] => "acceleration, m/s²",
});

recorded!(ConsoleCommand, console_command, "Surgeon console command (console/setpoint_cp)", {
    tip_setpoint_m: [f64; 3] => "tip position setpoint, m",
    desired_force_n: [f64; 3] => "desired contact force, N",
    mode_request: u8 => "ModeRequest: 0 no change, 1 idle, 2 position, 3 force, 4 reset",
    deadman: u8 => "1 while the deadman switch is pressed",
    clutch: u8 => "1 while the clutch is engaged",
}, fixed { _pad: [0; 5] });

recorded!(ControllerState, controller_state, "Force controller state (controller/operating_state)", {
    answers_step: u64 => "driver tick this state answers",
    desired_force_n: [f64; 3] => "desired contact force the law regulates to (rate limited), N",
    requested_force_n: [f64; 3] => "desired contact force as requested, N",
    measured_force_n: [f64; 3] => "measured contact force, N",
    setpoint_m: [f64; 3] => "console mode machine's effective tip setpoint, m",
    fault_bits: u32 => "fault bits",
    mode: u8 => "ControllerMode: 0 idle, 1 position, 2 force, 3 guard retract, 4 guard hold, 5 fault, 6 approach, 7 contact, 8 retract, 9 hold",
}, fixed { _pad: [0; 3] });

recorded!(Heartbeat, heartbeat, "Process heartbeat (<process>/heartbeat)", {
    pid: u32 => "process id",
    kind: u8 => "ProcessKind: 1 driver, 2 tracker, 3 estimator, 4 controller, 5 console, 6 recorder",
    state: u8 => "ProcessState: 1 starting, 2 running, 3 degraded, 4 stopping",
}, fixed { _pad: [0; 2] });
