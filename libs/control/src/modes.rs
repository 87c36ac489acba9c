//! The controller's mode machine: what the robot does with the surgeon's
//! console, tick by tick.
//!
//! A pure stepper in the Drake style: [`ModeMachine`] holds its immutable
//! [`ModeConfig`]; what evolves is a [`ModeState`] the caller owns; one tick
//! is [`ModeMachine::step`]`(&self, &mut ModeState, &ModeInputs, h) ->
//! ModeOutput`. Nothing allocates.
//!
//! ## Modes and transitions
//!
//! | mode | the robot | leaves to |
//! |---|---|---|
//! | [`Mode::Free`] | the tip follows the surgeon's setpoint (plus the heart motion if `free_follows_heart`) | `Force` → Approach; `Idle` → Hold |
//! | [`Mode::Approach`] | moves along the surface normal into the tissue at ≤ `approach_speed_m_s` relative to the heart point; tangential axes follow the setpoint | filtered force > `contact_threshold_n` for `contact_debounce_s` → Contact; `Position` → Free; `Idle` → Hold |
//! | [`Mode::Contact`] | normal axis: the force law at the rate-limited desired force; tangential: the setpoint relative to the heart point | `Position` → Retract; `Idle` → Hold |
//! | [`Mode::Retract`] | leaves along the normal at ≤ `retract_speed_m_s` until `retract_distance_m` above the contact point | then Free; `Idle` → Hold |
//! | [`Mode::Hold`] | stops following: every reference decelerates to rest and is held (relative to the heart point), no force rise | `Position` (deadman held, inputs fresh) → Free |
//! | [`Mode::Fault`] | as Hold, latched | `Reset` (deadman held, inputs fresh, no fault) → Free |
//!
//! Checked on every tick before the request, in this order: a fault or a
//! tripped guard → Fault; deadman released or the console stale → Hold;
//! the filtered normal force above `force_limit_n`, or the heart motion
//! lost (`heart_lost`: the estimate is unusable) for `heart_lost_grace_s`
//! without a break, in Approach or Contact →
//! Retract — a *safety retract*, after which no new approach starts until
//! the request leaves `Force` and comes back (no automatic re-engagement);
//! Free does not start an approach while the heart motion is lost. So **Contact is entered only from Approach**, and **every path
//! out of Contact goes through Retract, Hold or Fault** (the proptests below).
//!
//! ## Blends
//!
//! Two weights move each tick between 0 and 1 with the mode: the weight
//! of the force law on the normal axis (1 in Contact) and the weight of the
//! heart motion in the references (1 except in Free without
//! `free_follows_heart`). Each is `w = smoothstep(s)` of a phase
//! `s` that moves linearly towards its target by `h / blend_s` per tick:
//! C¹ (zero slope at both ends) and `|Δw| ≤ 1.5·h/blend_s` per tick, also
//! when a target flips mid-blend (then `w` is continuous but its slope
//! changes sign). Positions are never blended as jumps: every axis follows
//! its goal through an acceleration- and speed-limited reference
//! (`reference_accel_m_s2`, per-mode speeds), so the reference position and
//! velocity are continuous; in Contact the normal reference tracks the
//! measured tip, so leaving Contact starts from where the tool is.
//!
//! ## First tick
//!
//! [`ModeState::default`] is `Hold`, not started. The first `step` sets
//! every reference to the measured tip (relative to the heart point) at
//! rest, the weights to their Hold values without a blend, the force filter
//! to the measurement, then applies the transition rules of that tick.
//!
//! ## Coordinates
//!
//! Base frame, SI units. `normal_axis` is the surface normal and
//! `into_tissue` (±1) the direction along it that pushes into the tissue.
//! References are positions **relative to the heart point** (the tip minus
//! `heart_weight` times the heart's displacement). Forces are along the
//! normal, positive pushing the tool out (the sensor's force on the tip,
//! times `−into_tissue`).

use thiserror::Error;

/// The console's mode request (mirrors `beatforce_ipc::ModeRequest`, which
/// libs do not depend on).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum ModeRequest {
    /// Keep the current mode.
    #[default]
    NoChange,
    /// Stop: hold position, no force.
    Idle,
    /// Follow the tip setpoint in position (from Contact: via Retract).
    Position,
    /// Regulate the contact force (from Free: via Approach).
    Force,
    /// Clear a latched fault (a deliberate operator action).
    Reset,
}

/// The controller's mode.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Mode {
    /// Following the surgeon's setpoint.
    Free,
    /// Moving onto the surface along its normal.
    Approach,
    /// Constant force along the normal, setpoints tangentially.
    Contact,
    /// Leaving the surface along its normal.
    Retract,
    /// Stopped, holding position.
    #[default]
    Hold,
    /// Stopped on a fault, latched until `Reset`.
    Fault,
}

impl Mode {
    /// Lower-case name, for reports.
    pub fn name(self) -> &'static str {
        match self {
            Mode::Free => "free",
            Mode::Approach => "approach",
            Mode::Contact => "contact",
            Mode::Retract => "retract",
            Mode::Hold => "hold",
            Mode::Fault => "fault",
        }
    }
}

/// The mode machine's fixed settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ModeConfig {
    /// Base axis of the surface normal (0, 1, 2).
    pub normal_axis: usize,
    /// ±1: the direction along the normal that pushes into the tissue.
    pub into_tissue: f64,
    /// Blend time of every transition, s (default 0.2).
    pub blend_s: f64,
    /// Above this filtered normal force, Approach and Contact retract, N (default 10).
    pub force_limit_n: f64,
    /// Contact is detected above this filtered force, N (default 0.6).
    pub contact_threshold_n: f64,
    /// ... held this long, s (default 0.01).
    pub contact_debounce_s: f64,
    /// The heart motion lost this long in Approach or Contact retracts, s
    /// (default 0.1: 2.5 video frames; shorter losses only fade the
    /// feed-forward out and back in).
    pub heart_lost_grace_s: f64,
    /// Time constant of the force filter, s (default 0.01).
    pub force_filter_s: f64,
    /// Approach speed along the normal, relative to the heart point, m/s (default 0.005).
    pub approach_speed_m_s: f64,
    /// Retract speed, m/s (default 0.01).
    pub retract_speed_m_s: f64,
    /// Retract until this far above the contact point, m (default 0.01).
    pub retract_distance_m: f64,
    /// Speed limit of the references following the setpoint, m/s (default 0.05).
    pub follow_speed_m_s: f64,
    /// Acceleration limit of every reference, m/s² (default 0.5).
    pub reference_accel_m_s2: f64,
    /// Gain of the references' final approach to a goal, 1/s (default 40).
    pub reference_gain_per_s: f64,
    /// Rate limit of the desired force in Contact, N/s (default 20).
    pub force_rate_limit_n_s: f64,
    /// Largest desired force accepted, N (default 10); above: clamped.
    pub max_desired_force_n: f64,
    /// Free adds the heart motion to the setpoint (the surgeon sees the
    /// heart still) (default true).
    pub free_follows_heart: bool,
}

impl Default for ModeConfig {
    fn default() -> Self {
        Self {
            normal_axis: 2,
            into_tissue: -1.0,
            blend_s: 0.2,
            force_limit_n: 10.0,
            contact_threshold_n: 0.6,
            contact_debounce_s: 0.01,
            heart_lost_grace_s: 0.1,
            force_filter_s: 0.01,
            approach_speed_m_s: 0.005,
            retract_speed_m_s: 0.01,
            retract_distance_m: 0.01,
            follow_speed_m_s: 0.05,
            reference_accel_m_s2: 0.5,
            reference_gain_per_s: 40.0,
            force_rate_limit_n_s: 20.0,
            max_desired_force_n: 10.0,
            free_follows_heart: true,
        }
    }
}

/// Why a [`ModeConfig`] is unusable.
#[derive(Clone, Debug, PartialEq, Error)]
pub enum ModeConfigError {
    /// A setting that must be finite and positive is not.
    #[error("modes.{name} = {value} must be finite and > 0")]
    NotPositive {
        /// Setting.
        name: &'static str,
        /// Rejected value.
        value: f64,
    },
    /// `normal_axis` is not 0, 1 or 2.
    #[error("modes.normal_axis = {0} is out of range 0 | 1 | 2")]
    Axis(usize),
    /// `into_tissue` is not ±1.
    #[error("modes.into_tissue = {0} is out of range -1 | 1")]
    Direction(f64),
    /// The contact threshold is not below the force limit.
    #[error("modes.contact_threshold_n = {threshold} must be below force_limit_n = {limit}")]
    Threshold {
        /// Contact threshold, N.
        threshold: f64,
        /// Force limit, N.
        limit: f64,
    },
    /// The largest desired force is not below the force limit.
    #[error("modes.max_desired_force_n = {max} must not exceed force_limit_n = {limit}")]
    MaxForce {
        /// Largest desired force, N.
        max: f64,
        /// Force limit, N.
        limit: f64,
    },
}

impl ModeConfig {
    /// Checks every setting.
    pub fn validate(&self) -> Result<(), ModeConfigError> {
        if self.normal_axis > 2 {
            return Err(ModeConfigError::Axis(self.normal_axis));
        }
        if self.into_tissue != 1.0 && self.into_tissue != -1.0 {
            return Err(ModeConfigError::Direction(self.into_tissue));
        }
        for (name, value) in [
            ("blend_s", self.blend_s),
            ("force_limit_n", self.force_limit_n),
            ("contact_threshold_n", self.contact_threshold_n),
            ("contact_debounce_s", self.contact_debounce_s),
            ("heart_lost_grace_s", self.heart_lost_grace_s),
            ("force_filter_s", self.force_filter_s),
            ("approach_speed_m_s", self.approach_speed_m_s),
            ("retract_speed_m_s", self.retract_speed_m_s),
            ("retract_distance_m", self.retract_distance_m),
            ("follow_speed_m_s", self.follow_speed_m_s),
            ("reference_accel_m_s2", self.reference_accel_m_s2),
            ("reference_gain_per_s", self.reference_gain_per_s),
            ("force_rate_limit_n_s", self.force_rate_limit_n_s),
            ("max_desired_force_n", self.max_desired_force_n),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(ModeConfigError::NotPositive { name, value });
            }
        }
        if self.contact_threshold_n >= self.force_limit_n {
            return Err(ModeConfigError::Threshold {
                threshold: self.contact_threshold_n,
                limit: self.force_limit_n,
            });
        }
        if self.max_desired_force_n > self.force_limit_n {
            return Err(ModeConfigError::MaxForce {
                max: self.max_desired_force_n,
                limit: self.force_limit_n,
            });
        }
        Ok(())
    }
}

/// One tick's inputs.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ModeInputs {
    /// The console's request.
    pub request: ModeRequest,
    /// Deadman switch held.
    pub deadman: bool,
    /// Clutch engaged (the setpoint is ignored and re-indexed on release).
    pub clutch: bool,
    /// The surgeon's tip setpoint, base frame, m (relative to the heart point).
    pub tip_setpoint_m: [f64; 3],
    /// Desired normal contact force, N.
    pub desired_force_n: f64,
    /// Measured normal force, N (positive pushes the tool out).
    pub measured_force_n: f64,
    /// Measured tip position, base frame, m.
    pub tip_m: [f64; 3],
    /// Measured tip velocity, m/s.
    pub tip_velocity_m_s: [f64; 3],
    /// Heart point displacement (as the controller knows it), m.
    pub heart_m: [f64; 3],
    /// Its velocity, m/s.
    pub heart_velocity_m_s: [f64; 3],
    /// The console command is stale (or absent).
    pub console_stale: bool,
    /// Another input (sensor, heart estimate) is stale.
    pub input_stale: bool,
    /// The heart-motion feed-forward is unusable (the estimate is stale,
    /// not converged, or its tracking stopped): Approach and Contact
    /// retract, Free does not start an approach.
    pub heart_lost: bool,
    /// The force guard has tripped.
    pub guard_tripped: bool,
    /// Any other fault (model, driver).
    pub fault: bool,
}

/// What the machine carries between ticks.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ModeState {
    /// The current mode.
    pub mode: Mode,
    /// The first tick has been taken.
    pub started: bool,
    /// Reference positions relative to the heart point, m.
    pub reference_m: [f64; 3],
    /// Their velocities, m/s.
    pub reference_velocity_m_s: [f64; 3],
    /// Phase (linear, in [0, 1]) of the force weight.
    pub force_phase: f64,
    /// Phase of the heart weight.
    pub heart_phase: f64,
    /// Filtered normal force, N.
    pub filtered_force_n: f64,
    /// Time the filtered force has been above the contact threshold, s.
    pub above_threshold_s: f64,
    /// The rate-limited desired force, N.
    pub force_command_n: f64,
    /// The reference's normal coordinate at contact (or at the start of a
    /// retract without contact), m.
    pub contact_reference_m: f64,
    /// Clutch re-indexing offset added to the setpoint, m.
    pub setpoint_offset_m: [f64; 3],
    /// The clutch was engaged last tick.
    pub clutch_engaged: bool,
    /// Time in the current mode, s.
    pub time_in_mode_s: f64,
    /// A safety retract (force limit, heart motion lost) happened: no new
    /// approach until the request leaves `Force` and comes back.
    pub rearm_required: bool,
    /// How long the heart motion has been lost without a break, s.
    pub heart_lost_s: f64,
}

/// One tick's outputs.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ModeOutput {
    /// The mode after this tick's transitions.
    pub mode: Mode,
    /// The mode was entered on this tick (a transition happened).
    pub entered: bool,
    /// Weight of the force law on the normal axis, in [0, 1].
    pub force_weight: f64,
    /// Weight of the heart motion in the references, in [0, 1].
    pub heart_weight: f64,
    /// Its rate, 1/s.
    pub heart_weight_rate_per_s: f64,
    /// Reference positions relative to the heart point, m.
    pub reference_m: [f64; 3],
    /// Their velocities, m/s.
    pub reference_velocity_m_s: [f64; 3],
    /// Desired normal force for the force law (rate limited), N.
    pub force_command_n: f64,
    /// The filtered normal force, N.
    pub filtered_force_n: f64,
    /// The effective setpoint (surgeon's + clutch offset), m.
    pub setpoint_m: [f64; 3],
    /// Leaving Fault on this tick: the caller clears its guard latch.
    pub reset_guard: bool,
}

/// C¹ smoothstep `3s² − 2s³` on [0, 1].
pub fn smoothstep(s: f64) -> f64 {
    let s = s.clamp(0.0, 1.0);
    s * s * (3.0 - 2.0 * s)
}

fn smoothstep_slope(s: f64) -> f64 {
    let s = s.clamp(0.0, 1.0);
    6.0 * s * (1.0 - s)
}

/// The mode machine.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ModeMachine {
    config: ModeConfig,
}

impl ModeMachine {
    /// A machine with a validated config.
    pub fn new(config: ModeConfig) -> Result<Self, ModeConfigError> {
        config.validate()?;
        Ok(Self { config })
    }

    /// The settings.
    pub fn config(&self) -> &ModeConfig {
        &self.config
    }

    /// The state of the first tick.
    pub fn initial_state(&self) -> ModeState {
        ModeState::default()
    }

    fn heart_target(&self, mode: Mode) -> f64 {
        if mode == Mode::Free && !self.config.free_follows_heart {
            0.0
        } else {
            1.0
        }
    }

    /// One tick of `h` seconds. Allocation-free.
    pub fn step(&self, st: &mut ModeState, inp: &ModeInputs, h: f64) -> ModeOutput {
        let c = &self.config;
        let n = c.normal_axis;
        let s = c.into_tissue;
        let fin = |v: f64| if v.is_finite() { v } else { 0.0 };
        let measured = fin(inp.measured_force_n);
        if !st.started {
            st.started = true;
            st.mode = Mode::Hold;
            let w_h = self.heart_target(Mode::Hold);
            st.heart_phase = w_h;
            st.force_phase = 0.0;
            for i in 0..3 {
                st.reference_m[i] = fin(inp.tip_m[i] - w_h * inp.heart_m[i]);
                st.reference_velocity_m_s[i] = 0.0;
            }
            st.filtered_force_n = measured;
            st.force_command_n = measured.max(0.0);
        } else {
            let k = h / (c.force_filter_s + h);
            st.filtered_force_n += (measured - st.filtered_force_n) * k;
        }
        let f = st.filtered_force_n;
        if f > c.contact_threshold_n {
            st.above_threshold_s += h;
        } else {
            st.above_threshold_s = 0.0;
        }

        // Transitions: safety first, then the request.
        if inp.request != ModeRequest::Force {
            st.rearm_required = false;
        }
        st.heart_lost_s = if inp.heart_lost {
            st.heart_lost_s + h
        } else {
            0.0
        };
        let heart_gone = inp.heart_lost && st.heart_lost_s >= c.heart_lost_grace_s;
        let old = st.mode;
        let ready = inp.deadman && !inp.console_stale && !inp.input_stale;
        let mut next = old;
        let mut reset_guard = false;
        if inp.fault || inp.guard_tripped {
            next = Mode::Fault;
        } else if old == Mode::Fault {
            if ready && inp.request == ModeRequest::Reset {
                next = Mode::Free;
                reset_guard = true;
            }
        } else if !ready {
            next = Mode::Hold;
        } else if matches!(old, Mode::Approach | Mode::Contact)
            && (f > c.force_limit_n || heart_gone)
        {
            next = Mode::Retract;
            st.rearm_required = true;
        } else {
            next = match (old, inp.request) {
                (_, ModeRequest::Idle) => Mode::Hold,
                (Mode::Hold, ModeRequest::Position) => Mode::Free,
                (Mode::Free, ModeRequest::Force) if !inp.heart_lost && !st.rearm_required => {
                    Mode::Approach
                }
                (Mode::Approach, ModeRequest::Position) => Mode::Free,
                (Mode::Approach, _) if st.above_threshold_s >= c.contact_debounce_s => {
                    Mode::Contact
                }
                (Mode::Contact, ModeRequest::Position) => Mode::Retract,
                (Mode::Retract, _) => {
                    let height = -s * (st.reference_m[n] - st.contact_reference_m);
                    if height >= c.retract_distance_m && f < c.contact_threshold_n {
                        Mode::Free
                    } else {
                        Mode::Retract
                    }
                }
                (m, _) => m,
            };
        }
        let entered = next != old;
        if entered {
            st.mode = next;
            st.time_in_mode_s = 0.0;
            match next {
                Mode::Contact => {
                    st.contact_reference_m = st.reference_m[n];
                    st.force_command_n = f.max(0.0);
                }
                Mode::Retract if old != Mode::Contact => {
                    st.contact_reference_m = st.reference_m[n];
                }
                _ => {}
            }
        } else {
            st.time_in_mode_s += h;
        }
        let mode = st.mode;

        // Weights.
        let rate = h / c.blend_s;
        let towards = |phase: f64, target: f64| {
            if phase < target {
                (phase + rate).min(target)
            } else {
                (phase - rate).max(target)
            }
        };
        let force_target = if mode == Mode::Contact { 1.0 } else { 0.0 };
        st.force_phase = towards(st.force_phase, force_target);
        let heart_before = st.heart_phase;
        st.heart_phase = towards(st.heart_phase, self.heart_target(mode));
        let heart_weight = smoothstep(st.heart_phase);
        let heart_weight_rate = if st.heart_phase != heart_before {
            smoothstep_slope(st.heart_phase) * (st.heart_phase - heart_before).signum() / c.blend_s
        } else {
            0.0
        };

        // The setpoint, re-indexed across the clutch.
        let mut setpoint = [0.0; 3];
        for (i, sp) in setpoint.iter_mut().enumerate() {
            *sp = fin(inp.tip_setpoint_m[i]) + st.setpoint_offset_m[i];
        }
        if inp.clutch {
            st.clutch_engaged = true;
        } else if st.clutch_engaged {
            st.clutch_engaged = false;
            for (i, sp) in setpoint.iter_mut().enumerate() {
                // The goal stays where the reference is: no jump on release.
                st.setpoint_offset_m[i] = st.reference_m[i] - fin(inp.tip_setpoint_m[i]);
                *sp = st.reference_m[i];
            }
        }
        let following = !inp.clutch;

        // References.
        // `i` indexes a dozen per-axis arrays and is compared with the normal axis.
        #[allow(clippy::needless_range_loop)]
        for i in 0..3 {
            let tip_rel = fin(inp.tip_m[i] - heart_weight * inp.heart_m[i]);
            let tip_rel_v = fin(inp.tip_velocity_m_s[i] - heart_weight * inp.heart_velocity_m_s[i]);
            let (p, v) = (st.reference_m[i], st.reference_velocity_m_s[i]);
            if mode == Mode::Contact && i == n {
                // The force law drives the normal axis: the reference tracks
                // the tool, so that leaving Contact starts where it is.
                st.reference_m[i] = tip_rel;
                st.reference_velocity_m_s[i] = tip_rel_v;
                continue;
            }
            let v_des = match mode {
                Mode::Approach if i == n => s * c.approach_speed_m_s,
                Mode::Retract if i == n => -s * c.retract_speed_m_s,
                Mode::Hold | Mode::Fault => 0.0,
                _ if following => {
                    let e = setpoint[i] - p;
                    let mag = (c.reference_gain_per_s * e.abs())
                        .min((2.0 * c.reference_accel_m_s2 * e.abs()).sqrt())
                        .min(c.follow_speed_m_s);
                    mag.copysign(e)
                }
                _ => 0.0,
            };
            let dv = (v_des - v).clamp(-c.reference_accel_m_s2 * h, c.reference_accel_m_s2 * h);
            let v_next = v + dv;
            st.reference_velocity_m_s[i] = v_next;
            st.reference_m[i] = p + 0.5 * (v + v_next) * h;
        }

        // The desired force, rate limited (Contact only; elsewhere it
        // follows the filtered measurement, for a bumpless entry).
        if mode == Mode::Contact {
            let want = fin(inp.desired_force_n).clamp(0.0, c.max_desired_force_n);
            let step = c.force_rate_limit_n_s * h;
            st.force_command_n += (want - st.force_command_n).clamp(-step, step);
        } else {
            st.force_command_n = f.max(0.0);
        }

        ModeOutput {
            mode,
            entered,
            force_weight: smoothstep(st.force_phase),
            heart_weight,
            heart_weight_rate_per_s: heart_weight_rate,
            reference_m: st.reference_m,
            reference_velocity_m_s: st.reference_velocity_m_s,
            force_command_n: st.force_command_n,
            filtered_force_n: f,
            setpoint_m: setpoint,
            reset_guard,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const H: f64 = 0.7e-3;

    fn machine() -> ModeMachine {
        ModeMachine::new(ModeConfig::default()).unwrap()
    }

    fn ready(request: ModeRequest, force: f64) -> ModeInputs {
        ModeInputs {
            request,
            deadman: true,
            measured_force_n: force,
            desired_force_n: 2.0,
            ..Default::default()
        }
    }

    #[test]
    fn first_tick_holds_at_the_measured_tip() {
        let m = machine();
        let mut st = m.initial_state();
        let inp = ModeInputs {
            tip_m: [0.1, 0.2, 0.3],
            ..Default::default()
        };
        let out = m.step(&mut st, &inp, H);
        assert_eq!(out.mode, Mode::Hold);
        assert_eq!(out.reference_m, [0.1, 0.2, 0.3]);
        assert_eq!(out.force_weight, 0.0);
        assert_eq!(out.heart_weight, 1.0);
    }

    #[test]
    fn the_nominal_task() {
        let m = machine();
        let mut st = m.initial_state();
        let mut modes = vec![];
        let mut run = |st: &mut ModeState, inp: ModeInputs, ticks: usize| {
            for _ in 0..ticks {
                let out = m.step(st, &inp, H);
                if modes.last() != Some(&out.mode) {
                    modes.push(out.mode);
                }
            }
        };
        run(&mut st, ready(ModeRequest::Position, 0.0), 100);
        run(&mut st, ready(ModeRequest::Force, 0.0), 100);
        run(&mut st, ready(ModeRequest::Force, 1.0), 300);
        assert_eq!(st.mode, Mode::Contact);
        run(&mut st, ready(ModeRequest::Force, 11.0), 300);
        assert_eq!(st.mode, Mode::Retract);
        // The reference rises to the retract distance, then Free.
        run(&mut st, ready(ModeRequest::Position, 0.0), 5000);
        assert_eq!(
            modes,
            [
                Mode::Free,
                Mode::Approach,
                Mode::Contact,
                Mode::Retract,
                Mode::Free
            ]
        );
    }

    /// Runs `ticks` ticks of `inp`; the modes entered, in order.
    fn run(m: &ModeMachine, st: &mut ModeState, inp: ModeInputs, ticks: usize) -> Vec<Mode> {
        let mut entered = vec![];
        for _ in 0..ticks {
            let out = m.step(st, &inp, H);
            if out.entered {
                entered.push(out.mode);
            }
        }
        entered
    }

    fn in_contact(m: &ModeMachine) -> ModeState {
        let mut st = m.initial_state();
        run(m, &mut st, ready(ModeRequest::Position, 0.0), 10);
        run(m, &mut st, ready(ModeRequest::Force, 1.0), 300);
        assert_eq!(st.mode, Mode::Contact);
        st
    }

    #[test]
    fn heart_motion_lost_in_contact_retracts_and_does_not_reapproach_by_itself() {
        let m = machine();
        let mut st = in_contact(&m);
        let lost = ModeInputs {
            heart_lost: true,
            ..ready(ModeRequest::Force, 1.0)
        };
        // A loss shorter than the grace time only fades the feed-forward.
        let grace = (0.1 / H) as usize;
        assert!(run(&m, &mut st, lost, grace - 2).is_empty());
        run(&m, &mut st, ready(ModeRequest::Force, 1.0), 1);
        assert!(run(&m, &mut st, lost, grace - 2).is_empty());
        assert_eq!(st.mode, Mode::Contact);
        assert_eq!(run(&m, &mut st, lost, 3), [Mode::Retract]);
        // Off the tissue, the heart motion back, the request still Force:
        // Retract ends in Free and stays there (a safety retract needs a new
        // request).
        assert_eq!(
            run(&m, &mut st, ready(ModeRequest::Force, 0.0), 5000),
            [Mode::Free]
        );
        // The surgeon asks again: Position, then Force.
        run(&m, &mut st, ready(ModeRequest::Position, 0.0), 1);
        assert_eq!(
            run(&m, &mut st, ready(ModeRequest::Force, 0.0), 1),
            [Mode::Approach]
        );
    }

    #[test]
    fn no_approach_while_the_heart_motion_is_lost() {
        let m = machine();
        let mut st = m.initial_state();
        run(&m, &mut st, ready(ModeRequest::Position, 0.0), 10);
        let lost = ModeInputs {
            heart_lost: true,
            ..ready(ModeRequest::Force, 0.0)
        };
        assert!(run(&m, &mut st, lost, 500).is_empty());
        assert_eq!(st.mode, Mode::Free);
        // Once it is back, the (unchanged) request starts the approach: no
        // safety retract happened.
        assert_eq!(
            run(&m, &mut st, ready(ModeRequest::Force, 0.0), 1),
            [Mode::Approach]
        );
    }

    #[test]
    fn heart_motion_lost_in_approach_retracts() {
        let m = machine();
        let mut st = m.initial_state();
        run(&m, &mut st, ready(ModeRequest::Position, 0.0), 10);
        run(&m, &mut st, ready(ModeRequest::Force, 0.0), 10);
        assert_eq!(st.mode, Mode::Approach);
        let lost = ModeInputs {
            heart_lost: true,
            ..ready(ModeRequest::Force, 0.0)
        };
        assert_eq!(
            run(&m, &mut st, lost, (0.1 / H) as usize + 1),
            [Mode::Retract]
        );
    }

    #[test]
    fn the_force_limit_retract_needs_a_new_request_too() {
        let m = machine();
        let mut st = in_contact(&m);
        assert_eq!(
            run(&m, &mut st, ready(ModeRequest::Force, 11.0), 300),
            [Mode::Retract]
        );
        assert_eq!(
            run(&m, &mut st, ready(ModeRequest::Force, 0.0), 5000),
            [Mode::Free]
        );
    }

    #[test]
    fn the_desired_force_is_rate_limited_from_the_contact_force() {
        let m = machine();
        let mut st = m.initial_state();
        for r in [ModeRequest::Position, ModeRequest::Force] {
            m.step(&mut st, &ready(r, 0.0), H);
        }
        let mut last = None;
        for _ in 0..2000 {
            let mut inp = ready(ModeRequest::Force, 0.8);
            inp.desired_force_n = 4.0;
            let out = m.step(&mut st, &inp, H);
            if out.mode == Mode::Contact {
                if let Some(l) = last {
                    let d: f64 = out.force_command_n - l;
                    assert!(d.abs() <= 20.0 * H + 1e-12);
                } else {
                    assert!((out.force_command_n - 0.8).abs() < 0.1);
                }
                last = Some(out.force_command_n);
            }
        }
        assert_eq!(last, Some(4.0));
    }

    #[test]
    fn config_errors_are_typed() {
        let bad = ModeConfig {
            blend_s: 0.0,
            ..ModeConfig::default()
        };
        assert!(matches!(
            bad.validate(),
            Err(ModeConfigError::NotPositive {
                name: "blend_s",
                ..
            })
        ));
        let bad = ModeConfig {
            contact_threshold_n: 12.0,
            ..ModeConfig::default()
        };
        assert!(matches!(
            bad.validate(),
            Err(ModeConfigError::Threshold { .. })
        ));
        let bad = ModeConfig {
            normal_axis: 3,
            ..ModeConfig::default()
        };
        assert_eq!(bad.validate(), Err(ModeConfigError::Axis(3)));
        assert!(ModeConfig::default().validate().is_ok());
    }

    fn request() -> impl Strategy<Value = ModeRequest> {
        prop_oneof![
            Just(ModeRequest::NoChange),
            Just(ModeRequest::Idle),
            Just(ModeRequest::Position),
            Just(ModeRequest::Force),
            Just(ModeRequest::Reset),
        ]
    }

    fn inputs() -> impl Strategy<Value = (ModeInputs, usize)> {
        (
            request(),
            prop::bool::weighted(0.9),
            prop::bool::weighted(0.1),
            prop::bool::weighted(0.05),
            prop::bool::weighted(0.02),
            prop::bool::weighted(0.02),
            -1.0..14.0f64,
            -0.02..0.02f64,
            0.0..6.0f64,
            1usize..400,
            prop::bool::weighted(0.05),
        )
            .prop_map(
                |(request, deadman, clutch, stale, guard, fault, force, z, fd, ticks, lost)| {
                    (
                        ModeInputs {
                            request,
                            deadman,
                            clutch,
                            console_stale: stale,
                            heart_lost: lost,
                            guard_tripped: guard,
                            fault,
                            measured_force_n: force,
                            desired_force_n: fd,
                            tip_m: [0.0, 0.0, z],
                            tip_setpoint_m: [z, -z, z],
                            ..Default::default()
                        },
                        ticks,
                    )
                },
            )
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(200))]

        #[test]
        fn contact_only_from_approach_and_left_through_retract_or_hold(
            seq in prop::collection::vec(inputs(), 1..40)
        ) {
            let m = machine();
            let mut st = m.initial_state();
            let mut prev = st.mode;
            let mut last_w: Option<[f64; 2]> = None;
            let bound = H / m.config().blend_s * 1.5 + 1e-12;
            for (inp, ticks) in &seq {
                for _ in 0..*ticks {
                    let out = m.step(&mut st, inp, H);
                    if out.mode != prev {
                        if out.mode == Mode::Contact {
                            prop_assert_eq!(prev, Mode::Approach);
                        }
                        if prev == Mode::Contact {
                            prop_assert!(
                                matches!(out.mode, Mode::Retract | Mode::Hold | Mode::Fault),
                                "contact left to {:?}", out.mode
                            );
                        }
                    }
                    let w = [out.force_weight, out.heart_weight];
                    if let Some(lw) = last_w {
                        for k in 0..2 {
                            prop_assert!((w[k] - lw[k]).abs() <= bound, "weight {} jumped {} -> {}", k, lw[k], w[k]);
                        }
                    }
                    for v in w {
                        prop_assert!((0.0..=1.0).contains(&v));
                    }
                    last_w = Some(w);
                    prev = out.mode;
                }
            }
        }

        #[test]
        fn references_are_continuous(seq in prop::collection::vec(inputs(), 1..20)) {
            // Outside Contact every reference moves by at most
            // (|v| + a·h)·h per tick: its velocity is continuous.
            let m = machine();
            let c = *m.config();
            let mut st = m.initial_state();
            let mut last: Option<ModeOutput> = None;
            for (inp, ticks) in &seq {
                for _ in 0..*ticks {
                    let out = m.step(&mut st, inp, H);
                    if let Some(l) = last
                        && l.mode != Mode::Contact && out.mode != Mode::Contact
                    {
                        for i in 0..3 {
                            let dv = out.reference_velocity_m_s[i] - l.reference_velocity_m_s[i];
                            prop_assert!(dv.abs() <= c.reference_accel_m_s2 * H + 1e-12);
                        }
                    }
                    last = Some(out);
                }
            }
        }
    }
}
