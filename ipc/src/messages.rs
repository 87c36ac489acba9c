//! The wire types: `#[repr(C)]`, fixed size, no pointers, no implicit
//! padding (explicit `_pad` bytes that must be zero), `u8` for every bool and
//! enum (a `bool` or a Rust enum read from another process's memory may hold
//! an invalid bit pattern; a `u8` cannot), SI units in the field names.
//!
//! Every message starts with a [`Stamp`]: the caller's monotonic capture
//! time and the publisher's sequence number (the [`crate::Publisher`] writes
//! it; callers leave it 0).
//!
//! Each type's `#[type_name]` is its identity on the wire: iceoryx2 refuses to
//! connect ports whose type name, size or alignment differ. The `v1` in it is
//! bumped whenever a layout changes, so old and new binaries never talk.

use iceoryx2::prelude::ZeroCopySend;

use crate::bounds::{Bounds, Reject};

/// Capture time and sequence number, the first field of every message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend)]
#[repr(C)]
#[type_name("beatforce::v1::Stamp")]
pub struct Stamp {
    /// Monotonic capture time of the data (CLOCK_MONOTONIC, ns), set by the
    /// caller: the time the measurement was taken, not the time it was sent.
    pub capture_ns: u64,
    /// Per-publisher sequence number, 1, 2, 3, …; written by
    /// [`crate::Publisher::send`], whatever the caller put there.
    pub seq: u64,
}

impl Stamp {
    /// A stamp captured at `capture_ns`; the publisher fills in the sequence.
    pub const fn at(capture_ns: u64) -> Self {
        Self { capture_ns, seq: 0 }
    }
}

mod sealed {
    pub trait Sealed {}
}

/// A payload that may cross a process boundary. Implemented only by the
/// types of this module (sealed).
pub trait Message:
    Copy + core::fmt::Debug + ZeroCopySend + sealed::Sealed + Send + 'static
{
    /// The stable wire name, equal to the `#[type_name]` of the type.
    const TYPE_NAME: &'static str;
    /// The message's stamp.
    fn stamp(&self) -> Stamp;
    /// Overwrites the sequence number (the publisher's job).
    fn set_seq(&mut self, seq: u64);
    /// Content checks against `bounds`: flags and enums valid, padding zero,
    /// every float finite ([`Reject::NonFinite`]) and in range
    /// ([`Reject::OutOfRange`]). Time and sequence are checked elsewhere.
    fn check_content(&self, bounds: &Bounds) -> Result<(), Reject>;
}

// ---------------------------------------------------------------- helpers

fn all_finite(xs: &[f64]) -> bool {
    xs.iter().all(|x| x.is_finite())
}

fn each_within(xs: &[f64], limit: f64) -> bool {
    xs.iter().all(|x| x.abs() <= limit)
}

fn norm3(v: &[f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

fn finite_then(groups: &[&[f64]]) -> Result<(), Reject> {
    if groups.iter().all(|g| all_finite(g)) {
        Ok(())
    } else {
        Err(Reject::NonFinite)
    }
}

fn require(ok: bool) -> Result<(), Reject> {
    if ok { Ok(()) } else { Err(Reject::OutOfRange) }
}

/// `Some(false)` for 0, `Some(true)` for 1, `None` for anything else.
pub const fn flag_from_wire(v: u8) -> Option<bool> {
    match v {
        0 => Some(false),
        1 => Some(true),
        _ => None,
    }
}

/// 1 for `true`, 0 for `false`.
pub const fn flag_to_wire(v: bool) -> u8 {
    v as u8
}

macro_rules! wire_enum {
    ($(#[$m:meta])* $name:ident { $($(#[$vm:meta])* $v:ident = $n:literal),+ $(,)? }) => {
        $(#[$m])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        #[repr(u8)]
        pub enum $name {
            $($(#[$vm])* $v = $n),+
        }

        impl $name {
            /// Every value, in wire order.
            pub const ALL: &'static [$name] = &[$($name::$v),+];

            /// The value for a wire byte, `None` if no value has it.
            pub const fn from_wire(v: u8) -> Option<Self> {
                match v {
                    $($n => Some($name::$v),)+
                    _ => None,
                }
            }

            /// The wire byte.
            pub const fn to_wire(self) -> u8 {
                self as u8
            }
        }

        impl TryFrom<u8> for $name {
            type Error = u8;
            /// The value for a wire byte; the byte itself as the error.
            fn try_from(v: u8) -> Result<Self, u8> {
                Self::from_wire(v).ok_or(v)
            }
        }
    };
}

wire_enum! {
    /// The processes of a beatforce system (heartbeat `kind`, and the prefix
    /// of each process's heartbeat channel).
    ProcessKind {
        /// `d2m2-driver`: the robot (or its simulated plant).
        D2m2Driver = 1,
        /// `davinci-tracker`: heart tracking (or its emulation).
        DavinciTracker = 2,
        /// `heart-estimator`: predicts heart motion across the tracking latency.
        HeartEstimator = 3,
        /// `force-controller`.
        ForceController = 4,
        /// `console`: the surgeon's master console.
        Console = 5,
        /// `recorder`.
        Recorder = 6,
    }
}

impl ProcessKind {
    /// The process name, as used in channel names (`<name>/heartbeat`).
    pub const fn name(self) -> &'static str {
        match self {
            ProcessKind::D2m2Driver => "d2m2_driver",
            ProcessKind::DavinciTracker => "davinci_tracker",
            ProcessKind::HeartEstimator => "heart_estimator",
            ProcessKind::ForceController => "force_controller",
            ProcessKind::Console => "console",
            ProcessKind::Recorder => "recorder",
        }
    }
}

wire_enum! {
    /// The life-cycle state a process reports in its heartbeat.
    ProcessState {
        /// Initialising; not yet producing data.
        Starting = 1,
        /// Producing data normally.
        Running = 2,
        /// Running with a fault it reports elsewhere (e.g. controller fault bits).
        Degraded = 3,
        /// Last heartbeat of a clean shutdown: monitors report it `Dead` at once.
        Stopping = 4,
    }
}

wire_enum! {
    /// What the console asks the controller to do.
    ModeRequest {
        /// Keep the current mode.
        NoChange = 0,
        /// No force control: hold position, zero desired force.
        Idle = 1,
        /// Follow the tip setpoint in position.
        Position = 2,
        /// Regulate the contact force to the desired force.
        Force = 3,
        /// Reset a latched force guard / fault (deliberate operator action).
        Reset = 4,
    }
}

wire_enum! {
    /// The controller's operating mode, reported in [`ControllerState`].
    ControllerMode {
        /// Not controlling (no torque, or gravity compensation only).
        Idle = 0,
        /// Following the tip setpoint in position.
        Position = 1,
        /// Regulating the contact force.
        Force = 2,
        /// The force guard tripped: leaving the tissue.
        GuardRetract = 3,
        /// The force guard tripped and the tip is clear: holding position.
        GuardHold = 4,
        /// A fault stops control; see the fault bits.
        Fault = 5,
        /// Console mode machine: moving onto the surface along its normal.
        Approach = 6,
        /// Console mode machine: constant force along the normal, the
        /// surgeon's setpoints tangentially.
        Contact = 7,
        /// Console mode machine: leaving the surface along its normal.
        Retract = 8,
        /// Console mode machine: stopped (deadman released, stale input),
        /// holding position.
        Hold = 9,
    }
}

/// Fault bits of [`ControllerState::fault_bits`].
pub mod fault {
    /// The joint state is stale, missing or invalid.
    pub const JOINT_STATE: u32 = 1 << 0;
    /// The measured wrench is stale, missing or invalid.
    pub const WRENCH: u32 = 1 << 1;
    /// The heart-motion estimate is stale, not converged or invalid.
    pub const HEART_ESTIMATE: u32 = 1 << 2;
    /// The console command is stale or invalid.
    pub const CONSOLE: u32 = 1 << 3;
    /// The deadman switch is released.
    pub const DEADMAN: u32 = 1 << 4;
    /// The force guard latched.
    pub const FORCE_GUARD: u32 = 1 << 5;
    /// A peer process is stale or dead (liveness).
    pub const PEER: u32 = 1 << 6;
    /// Every defined bit.
    pub const ALL: u32 = (1 << 7) - 1;
}

// ---------------------------------------------------------------- messages

/// Measured joint state of the D2M2 robot (`d2m2/measured_js`).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("beatforce::v1::JointState")]
pub struct JointState {
    /// Capture time and sequence.
    pub stamp: Stamp,
    /// Simulation step (tick) index, for lockstep; the real robot counts its
    /// servo cycles.
    pub step: u64,
    /// Joint positions, rad.
    pub q_rad: [f64; 5],
    /// Joint velocities, rad/s.
    pub qd_rad_s: [f64; 5],
}

/// Measured tip wrench, force part, in the base frame (`d2m2/measured_cf`).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("beatforce::v1::TipWrench")]
pub struct TipWrench {
    /// Capture time and sequence.
    pub stamp: Stamp,
    /// Step index of the joint state sampled at the same instant.
    pub step: u64,
    /// Contact force on the tip, base frame, N.
    pub force_n: [f64; 3],
}

/// Joint torque command (`d2m2/servo_jf`).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("beatforce::v2::JointTorqueCommand")]
pub struct JointTorqueCommand {
    /// Capture time (of the state it answers, or of the computation) and sequence.
    pub stamp: Stamp,
    /// The `step` of the [`JointState`] this command answers: the driver
    /// applies it to that step in lockstep and measures the round trip.
    pub answers_step: u64,
    /// Joint torques, N·m.
    pub tau_nm: [f64; 5],
    /// Provenance: the sequence number of the [`HeartEstimate`] the command
    /// was computed with (0: none), so a replay feeds the same one.
    pub heart_seq: u64,
    /// Provenance: the sequence number of the [`ConsoleCommand`] it was
    /// computed with (0: none).
    pub console_seq: u64,
}

/// One da Vinci tracking sample of the heart surface (`davinci/measured_cp`).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("beatforce::v1::TrackingSample")]
pub struct TrackingSample {
    /// `capture_ns` is the camera capture time of the image the point was
    /// measured in (earlier than the send time by the tracking latency).
    pub stamp: Stamp,
    /// Tracked point, base frame, m.
    pub position_m: [f64; 3],
    /// 1 if the tracker found the point, 0 if not (position then meaningless).
    pub valid: u8,
    /// Zero.
    pub _pad: [u8; 7],
}

/// The tracker's status after one driver tick (`davinci/operating_state`):
/// published once per tick it processed, after the [`TrackingSample`]s it
/// released on that tick, so a subscriber that has it has those samples too.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
#[type_name("beatforce::v1::TrackerStatus")]
pub struct TrackerStatus {
    /// The driver tick's capture time, and sequence.
    pub stamp: Stamp,
    /// The driver tick (`JointState::step`) this status closes.
    pub step: u64,
    /// Samples sent on `davinci/measured_cp` so far (this tick's included).
    pub samples_sent: u64,
    /// Frames captured so far.
    pub captured: u64,
    /// Frames dropped so far (the point was not found).
    pub dropped: u64,
}

/// Heart-motion estimate for the force controller (`heart/estimate`).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("beatforce::v2::HeartEstimate")]
pub struct HeartEstimate {
    /// `capture_ns` is the instant the estimate is for.
    pub stamp: Stamp,
    /// Position, base frame, m.
    pub x_m: [f64; 3],
    /// Velocity, m/s.
    pub xd_m_s: [f64; 3],
    /// Acceleration, m/s².
    pub xdd_m_s2: [f64; 3],
    /// Position standard deviation (confidence), m, ≥ 0.
    pub position_std_m: f64,
    /// Age of the newest tracking measurement used, ns.
    pub newest_measurement_age_ns: u64,
    /// The estimated heart rate, Hz, in [0, 5]; 0 for estimators that do
    /// not model it.
    pub heart_rate_hz: f64,
    /// 1 once the estimator has converged.
    pub converged: u8,
    /// 1 if tracking is stale (the estimate is a pure prediction).
    pub tracking_stale: u8,
    /// Zero.
    pub _pad: [u8; 6],
}

/// The largest heart rate an estimate may carry, Hz (300 beats/min).
pub const MAX_HEART_RATE_HZ: f64 = 5.0;

/// Ground-truth heart motion of the simulated plant (`heart/measured_cp`).
/// A type of its own, so the controller can never take the truth for an
/// estimate by mistake.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("beatforce::v1::HeartTruth")]
pub struct HeartTruth {
    /// `capture_ns` is the simulated instant.
    pub stamp: Stamp,
    /// Position, base frame, m.
    pub x_m: [f64; 3],
    /// Velocity, m/s.
    pub xd_m_s: [f64; 3],
    /// Acceleration, m/s².
    pub xdd_m_s2: [f64; 3],
}

/// The surgeon console's command (`console/setpoint_cp`).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("beatforce::v1::ConsoleCommand")]
pub struct ConsoleCommand {
    /// Capture time and sequence.
    pub stamp: Stamp,
    /// Tip position setpoint, base frame, m.
    pub tip_setpoint_m: [f64; 3],
    /// Desired contact force, base frame, N.
    pub desired_force_n: [f64; 3],
    /// A [`ModeRequest`].
    pub mode_request: u8,
    /// 1 while the deadman switch is pressed.
    pub deadman: u8,
    /// 1 while the clutch is engaged (master decoupled from the robot).
    pub clutch: u8,
    /// Zero.
    pub _pad: [u8; 5],
}

/// The force controller's state (`controller/operating_state`).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("beatforce::v2::ControllerState")]
pub struct ControllerState {
    /// Capture time and sequence.
    pub stamp: Stamp,
    /// The driver tick (`JointState::step`) this state answers.
    pub answers_step: u64,
    /// Desired contact force the law regulates to (rate limited), N.
    pub desired_force_n: [f64; 3],
    /// The desired contact force as requested (the surgeon's, or the
    /// scenario's command profile), N.
    pub requested_force_n: [f64; 3],
    /// Measured contact force, N.
    pub measured_force_n: [f64; 3],
    /// The effective tip setpoint of the console mode machine (the
    /// surgeon's plus the clutch offset; relative to the heart point in
    /// Contact), m, base frame; zero without a console.
    pub setpoint_m: [f64; 3],
    /// [`fault`] bits.
    pub fault_bits: u32,
    /// A [`ControllerMode`].
    pub mode: u8,
    /// Zero.
    pub _pad: [u8; 3],
}

/// A process heartbeat (`<process>/heartbeat`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
#[type_name("beatforce::v1::Heartbeat")]
pub struct Heartbeat {
    /// Capture time and sequence.
    pub stamp: Stamp,
    /// The sender's process id.
    pub pid: u32,
    /// A [`ProcessKind`].
    pub kind: u8,
    /// A [`ProcessState`].
    pub state: u8,
    /// Zero.
    pub _pad: [u8; 2],
}

// Layouts are part of the wire contract: no implicit padding, fixed sizes.
const _: () = {
    use core::mem::{align_of, size_of};
    assert!(size_of::<Stamp>() == 16);
    assert!(size_of::<JointState>() == 104);
    assert!(size_of::<TipWrench>() == 48);
    assert!(size_of::<JointTorqueCommand>() == 80);
    assert!(size_of::<TrackerStatus>() == 48);
    assert!(size_of::<TrackingSample>() == 48);
    assert!(size_of::<HeartEstimate>() == 120);
    assert!(size_of::<HeartTruth>() == 88);
    assert!(size_of::<ConsoleCommand>() == 72);
    assert!(size_of::<ControllerState>() == 128);
    assert!(size_of::<Heartbeat>() == 24);
    assert!(align_of::<JointState>() == 8);
    assert!(align_of::<Heartbeat>() == 8);
};

// ---------------------------------------------------------------- constructors

impl JointState {
    /// A joint state captured at `capture_ns` for simulation step `step`.
    pub fn new(capture_ns: u64, step: u64, q_rad: [f64; 5], qd_rad_s: [f64; 5]) -> Self {
        Self {
            stamp: Stamp::at(capture_ns),
            step,
            q_rad,
            qd_rad_s,
        }
    }
}

impl TipWrench {
    /// A wrench captured at `capture_ns`, same instant as joint-state `step`.
    pub fn new(capture_ns: u64, step: u64, force_n: [f64; 3]) -> Self {
        Self {
            stamp: Stamp::at(capture_ns),
            step,
            force_n,
        }
    }
}

impl JointTorqueCommand {
    /// A command answering joint-state step `answers_step`.
    pub fn new(capture_ns: u64, answers_step: u64, tau_nm: [f64; 5]) -> Self {
        Self {
            stamp: Stamp::at(capture_ns),
            answers_step,
            tau_nm,
            heart_seq: 0,
            console_seq: 0,
        }
    }

    /// The same command, naming the heart estimate and console command it
    /// was computed with (their sequence numbers; 0: none).
    pub fn with_inputs(mut self, heart_seq: u64, console_seq: u64) -> Self {
        self.heart_seq = heart_seq;
        self.console_seq = console_seq;
        self
    }
}

impl TrackerStatus {
    /// The status closing driver tick `step` (captured at `capture_ns`).
    pub fn new(capture_ns: u64, step: u64, samples_sent: u64, captured: u64, dropped: u64) -> Self {
        Self {
            stamp: Stamp::at(capture_ns),
            step,
            samples_sent,
            captured,
            dropped,
        }
    }
}

impl TrackingSample {
    /// A tracking sample from an image captured at `capture_ns`.
    pub fn new(capture_ns: u64, position_m: [f64; 3], valid: bool) -> Self {
        Self {
            stamp: Stamp::at(capture_ns),
            position_m,
            valid: flag_to_wire(valid),
            _pad: [0; 7],
        }
    }
    /// The valid flag; `None` for an invalid byte (never for a received sample).
    pub fn valid(&self) -> Option<bool> {
        flag_from_wire(self.valid)
    }
}

impl HeartEstimate {
    /// An estimate for the instant `capture_ns`.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        capture_ns: u64,
        x_m: [f64; 3],
        xd_m_s: [f64; 3],
        xdd_m_s2: [f64; 3],
        position_std_m: f64,
        newest_measurement_age_ns: u64,
        converged: bool,
        tracking_stale: bool,
    ) -> Self {
        Self {
            stamp: Stamp::at(capture_ns),
            x_m,
            xd_m_s,
            xdd_m_s2,
            position_std_m,
            newest_measurement_age_ns,
            heart_rate_hz: 0.0,
            converged: flag_to_wire(converged),
            tracking_stale: flag_to_wire(tracking_stale),
            _pad: [0; 6],
        }
    }
    /// The same estimate with the estimated heart rate, Hz.
    pub fn with_heart_rate(mut self, heart_rate_hz: f64) -> Self {
        self.heart_rate_hz = heart_rate_hz;
        self
    }
    /// The converged flag.
    pub fn converged(&self) -> Option<bool> {
        flag_from_wire(self.converged)
    }
    /// The tracking-stale flag.
    pub fn tracking_stale(&self) -> Option<bool> {
        flag_from_wire(self.tracking_stale)
    }
}

impl HeartTruth {
    /// The true heart motion at the simulated instant `capture_ns`.
    pub fn new(capture_ns: u64, x_m: [f64; 3], xd_m_s: [f64; 3], xdd_m_s2: [f64; 3]) -> Self {
        Self {
            stamp: Stamp::at(capture_ns),
            x_m,
            xd_m_s,
            xdd_m_s2,
        }
    }
}

impl ConsoleCommand {
    /// A console command captured at `capture_ns`.
    pub fn new(
        capture_ns: u64,
        tip_setpoint_m: [f64; 3],
        desired_force_n: [f64; 3],
        mode_request: ModeRequest,
        deadman: bool,
        clutch: bool,
    ) -> Self {
        Self {
            stamp: Stamp::at(capture_ns),
            tip_setpoint_m,
            desired_force_n,
            mode_request: mode_request.to_wire(),
            deadman: flag_to_wire(deadman),
            clutch: flag_to_wire(clutch),
            _pad: [0; 5],
        }
    }
    /// The mode request.
    pub fn mode_request(&self) -> Option<ModeRequest> {
        ModeRequest::from_wire(self.mode_request)
    }
    /// The deadman flag.
    pub fn deadman(&self) -> Option<bool> {
        flag_from_wire(self.deadman)
    }
    /// The clutch flag.
    pub fn clutch(&self) -> Option<bool> {
        flag_from_wire(self.clutch)
    }
}

impl ControllerState {
    /// A controller state captured at `capture_ns`.
    pub fn new(
        capture_ns: u64,
        mode: ControllerMode,
        desired_force_n: [f64; 3],
        measured_force_n: [f64; 3],
        fault_bits: u32,
    ) -> Self {
        Self {
            stamp: Stamp::at(capture_ns),
            answers_step: 0,
            desired_force_n,
            requested_force_n: desired_force_n,
            measured_force_n,
            setpoint_m: [0.0; 3],
            fault_bits,
            mode: mode.to_wire(),
            _pad: [0; 3],
        }
    }
    /// The same state, naming the tick it answers, the force as requested
    /// and the mode machine's setpoint.
    pub fn with_task(
        mut self,
        answers_step: u64,
        requested_force_n: [f64; 3],
        setpoint_m: [f64; 3],
    ) -> Self {
        self.answers_step = answers_step;
        self.requested_force_n = requested_force_n;
        self.setpoint_m = setpoint_m;
        self
    }
    /// The mode.
    pub fn mode(&self) -> Option<ControllerMode> {
        ControllerMode::from_wire(self.mode)
    }
}

impl Heartbeat {
    /// A heartbeat of process `pid` of kind `kind` at `capture_ns`.
    pub fn new(capture_ns: u64, kind: ProcessKind, pid: u32, state: ProcessState) -> Self {
        Self {
            stamp: Stamp::at(capture_ns),
            pid,
            kind: kind.to_wire(),
            state: state.to_wire(),
            _pad: [0; 2],
        }
    }
    /// The process kind.
    pub fn kind(&self) -> Option<ProcessKind> {
        ProcessKind::from_wire(self.kind)
    }
    /// The process state.
    pub fn state(&self) -> Option<ProcessState> {
        ProcessState::from_wire(self.state)
    }
}

// ---------------------------------------------------------------- checks

macro_rules! message {
    ($t:ty, $name:literal) => {
        impl sealed::Sealed for $t {}
        impl Message for $t {
            const TYPE_NAME: &'static str = $name;
            fn stamp(&self) -> Stamp {
                self.stamp
            }
            fn set_seq(&mut self, seq: u64) {
                self.stamp.seq = seq;
            }
            fn check_content(&self, bounds: &Bounds) -> Result<(), Reject> {
                check(self, bounds)
            }
        }
    };
}

message!(JointState, "beatforce::v1::JointState");
message!(TipWrench, "beatforce::v1::TipWrench");
message!(JointTorqueCommand, "beatforce::v2::JointTorqueCommand");
message!(TrackerStatus, "beatforce::v1::TrackerStatus");
message!(TrackingSample, "beatforce::v1::TrackingSample");
message!(HeartEstimate, "beatforce::v2::HeartEstimate");
message!(HeartTruth, "beatforce::v1::HeartTruth");
message!(ConsoleCommand, "beatforce::v1::ConsoleCommand");
message!(ControllerState, "beatforce::v2::ControllerState");
message!(Heartbeat, "beatforce::v1::Heartbeat");

trait Check {
    fn check(&self, b: &Bounds) -> Result<(), Reject>;
}

fn check<T: Check>(m: &T, b: &Bounds) -> Result<(), Reject> {
    m.check(b)
}

impl Check for JointState {
    fn check(&self, b: &Bounds) -> Result<(), Reject> {
        finite_then(&[&self.q_rad, &self.qd_rad_s])?;
        require(each_within(&self.q_rad, b.q_rad) && each_within(&self.qd_rad_s, b.qd_rad_s))
    }
}

impl Check for TipWrench {
    fn check(&self, b: &Bounds) -> Result<(), Reject> {
        finite_then(&[&self.force_n])?;
        require(norm3(&self.force_n) <= b.force_n)
    }
}

impl Check for JointTorqueCommand {
    fn check(&self, b: &Bounds) -> Result<(), Reject> {
        finite_then(&[&self.tau_nm])?;
        require(each_within(&self.tau_nm, b.torque_nm))
    }
}

impl Check for TrackingSample {
    fn check(&self, b: &Bounds) -> Result<(), Reject> {
        require(self._pad == [0; 7])?;
        match flag_from_wire(self.valid) {
            None => Err(Reject::OutOfRange),
            // An invalid sample carries no position; its bytes are not used.
            Some(false) => Ok(()),
            Some(true) => {
                finite_then(&[&self.position_m])?;
                require(norm3(&self.position_m) <= b.position_m)
            }
        }
    }
}

fn check_motion(x: &[f64; 3], xd: &[f64; 3], xdd: &[f64; 3], b: &Bounds) -> Result<(), Reject> {
    finite_then(&[x, xd, xdd])?;
    require(norm3(x) <= b.position_m && norm3(xd) <= b.velocity_m_s && norm3(xdd) <= b.accel_m_s2)
}

impl Check for HeartEstimate {
    fn check(&self, b: &Bounds) -> Result<(), Reject> {
        require(
            self._pad == [0; 6]
                && flag_from_wire(self.converged).is_some()
                && flag_from_wire(self.tracking_stale).is_some(),
        )?;
        finite_then(&[
            &self.x_m,
            &self.xd_m_s,
            &self.xdd_m_s2,
            &[self.position_std_m, self.heart_rate_hz],
        ])?;
        check_motion(&self.x_m, &self.xd_m_s, &self.xdd_m_s2, b)?;
        require((0.0..=MAX_HEART_RATE_HZ).contains(&self.heart_rate_hz))?;
        require(
            self.position_std_m >= 0.0
                && self.position_std_m <= b.position_std_m
                && self.newest_measurement_age_ns <= b.measurement_age_ns,
        )
    }
}

impl Check for HeartTruth {
    fn check(&self, b: &Bounds) -> Result<(), Reject> {
        check_motion(&self.x_m, &self.xd_m_s, &self.xdd_m_s2, b)
    }
}

impl Check for ConsoleCommand {
    fn check(&self, b: &Bounds) -> Result<(), Reject> {
        require(
            self._pad == [0; 5]
                && ModeRequest::from_wire(self.mode_request).is_some()
                && flag_from_wire(self.deadman).is_some()
                && flag_from_wire(self.clutch).is_some(),
        )?;
        finite_then(&[&self.tip_setpoint_m, &self.desired_force_n])?;
        require(
            norm3(&self.tip_setpoint_m) <= b.position_m
                && norm3(&self.desired_force_n) <= b.force_n,
        )
    }
}

impl Check for ControllerState {
    fn check(&self, b: &Bounds) -> Result<(), Reject> {
        require(
            self._pad == [0; 3]
                && ControllerMode::from_wire(self.mode).is_some()
                && self.fault_bits & !fault::ALL == 0,
        )?;
        finite_then(&[
            &self.desired_force_n,
            &self.requested_force_n,
            &self.measured_force_n,
            &self.setpoint_m,
        ])?;
        require(
            norm3(&self.desired_force_n) <= b.force_n
                && norm3(&self.requested_force_n) <= b.force_n
                && norm3(&self.measured_force_n) <= b.force_n
                && norm3(&self.setpoint_m) <= b.position_m,
        )
    }
}

impl Check for TrackerStatus {
    fn check(&self, _b: &Bounds) -> Result<(), Reject> {
        // Counters: at most one sample per captured frame.
        require(self.samples_sent <= self.captured && self.dropped <= self.captured)
    }
}

impl Check for Heartbeat {
    fn check(&self, _b: &Bounds) -> Result<(), Reject> {
        require(
            self._pad == [0; 2]
                && self.pid != 0
                && ProcessKind::from_wire(self.kind).is_some()
                && ProcessState::from_wire(self.state).is_some(),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn type_name<T: ZeroCopySend>() -> &'static str {
        // SAFETY: reading the name has no precondition; `unsafe` in the
        // trait only reminds implementers to keep layouts equal.
        unsafe { <T as ZeroCopySend>::type_name() }
    }

    #[test]
    fn type_names_match_the_wire_attribute() {
        assert_eq!(type_name::<JointState>(), JointState::TYPE_NAME);
        assert_eq!(type_name::<TipWrench>(), TipWrench::TYPE_NAME);
        assert_eq!(
            type_name::<JointTorqueCommand>(),
            JointTorqueCommand::TYPE_NAME
        );
        assert_eq!(type_name::<TrackingSample>(), TrackingSample::TYPE_NAME);
        assert_eq!(type_name::<TrackerStatus>(), TrackerStatus::TYPE_NAME);
        assert_eq!(type_name::<HeartEstimate>(), HeartEstimate::TYPE_NAME);
        assert_eq!(type_name::<HeartTruth>(), HeartTruth::TYPE_NAME);
        assert_eq!(type_name::<ConsoleCommand>(), ConsoleCommand::TYPE_NAME);
        assert_eq!(type_name::<ControllerState>(), ControllerState::TYPE_NAME);
        assert_eq!(type_name::<Heartbeat>(), Heartbeat::TYPE_NAME);
        assert_eq!(type_name::<Stamp>(), "beatforce::v1::Stamp");
    }

    #[test]
    fn wire_enums_round_trip_and_reject_unknown_bytes() {
        for k in ProcessKind::ALL {
            assert_eq!(ProcessKind::from_wire(k.to_wire()), Some(*k));
        }
        for m in ModeRequest::ALL {
            assert_eq!(ModeRequest::try_from(m.to_wire()), Ok(*m));
        }
        for m in ControllerMode::ALL {
            assert_eq!(ControllerMode::from_wire(m.to_wire()), Some(*m));
        }
        for s in ProcessState::ALL {
            assert_eq!(ProcessState::from_wire(s.to_wire()), Some(*s));
        }
        assert_eq!(ProcessKind::from_wire(0), None);
        assert_eq!(ProcessState::try_from(200), Err(200));
        assert_eq!(ControllerMode::from_wire(10), None);
        assert_eq!(flag_from_wire(2), None);
        assert_eq!(flag_from_wire(1), Some(true));
    }

    #[test]
    fn content_checks() {
        let b = Bounds::default();
        let mut js = JointState::new(1, 0, [0.1; 5], [0.0; 5]);
        assert_eq!(js.check_content(&b), Ok(()));
        js.qd_rad_s[2] = f64::INFINITY;
        assert_eq!(js.check_content(&b), Err(Reject::NonFinite));
        js.qd_rad_s[2] = 0.0;
        js.q_rad[4] = 3.2;
        assert_eq!(js.check_content(&b), Err(Reject::OutOfRange));

        let mut c = ConsoleCommand::new(
            1,
            [0.0; 3],
            [1.0, 0.0, 0.0],
            ModeRequest::Force,
            true,
            false,
        );
        assert_eq!(c.check_content(&b), Ok(()));
        c.deadman = 7;
        assert_eq!(c.check_content(&b), Err(Reject::OutOfRange));

        let t = TrackingSample {
            valid: 0,
            position_m: [f64::NAN; 3],
            ..TrackingSample::new(1, [0.0; 3], false)
        };
        assert_eq!(
            t.check_content(&b),
            Ok(()),
            "an invalid sample's position is not read"
        );
        let t = TrackingSample::new(1, [f64::NAN, 0.0, 0.0], true);
        assert_eq!(t.check_content(&b), Err(Reject::NonFinite));

        let mut e = HeartEstimate::new(1, [0.0; 3], [0.0; 3], [0.0; 3], 0.001, 5, true, false);
        assert_eq!(e.check_content(&b), Ok(()));
        e.position_std_m = -1.0;
        assert_eq!(e.check_content(&b), Err(Reject::OutOfRange));

        let mut s =
            ControllerState::new(1, ControllerMode::Force, [0.0; 3], [0.0; 3], fault::DEADMAN);
        assert_eq!(s.check_content(&b), Ok(()));
        s.fault_bits = 1 << 31;
        assert_eq!(s.check_content(&b), Err(Reject::OutOfRange));

        let mut h = Heartbeat::new(1, ProcessKind::Console, 42, ProcessState::Running);
        assert_eq!(h.check_content(&b), Ok(()));
        h._pad = [1, 0];
        assert_eq!(h.check_content(&b), Err(Reject::OutOfRange));
    }
}
