//! The console task's metrics ([`ContactMetrics`]), one tick at a time.
//!
//! [`ContactMeter`] is fed by whoever knows the plant's truth: the
//! offline simulator (every tick, in process) and the `d2m2-driver`'s
//! simulated backend in a multi-process session, where the controller's
//! mode, desired force and setpoint of a tick arrive on
//! `controller/operating_state` after the tick. It therefore takes two
//! inputs per tick:
//!
//! * [`ContactMeter::observe_plant`], every applied tick, in tick order: the
//!   true normal force and the joint torques applied (peak force, peak force
//!   rate, largest torque step);
//! * [`ContactMeter::observe_mode`], for every tick whose controller state is
//!   known, in tick order: the mode, the surgeon's desired normal force, the
//!   true force, the tip relative to the true heart point and the
//!   surgeon's (re-indexed) setpoint. Ticks without one are not counted.
//!
//! Allocation-free after [`ContactMeter::new`]: the transition log holds at
//! most [`ContactMeter::MAX_TRANSITIONS`] entries (further ones are counted in
//! `transitions_dropped`).

use beatforce_control::Mode;
use beatforce_d2m2::Vector5;

/// The metrics of a console-driven run, from the *true* contact force and
/// tip, along the surface normal.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ContactMetrics {
    /// RMS of true normal force − the surgeon's desired force over the ticks
    /// in Contact, leaving out `settle_s` after each change of the desired
    /// force and after the entry blend (`blend_s + settle_s` from entering
    /// Contact), N.
    pub normal_force_rms_n: f64,
    /// RMS over the ticks in Contact of the tangential distance between the
    /// tip relative to the true heart point and the surgeon's (re-indexed)
    /// setpoint, mm.
    pub tangential_tracking_rms_mm: f64,
    /// Largest true normal force of the run, N.
    pub peak_force_n: f64,
    /// Largest |ΔF|/h of the true normal force between ticks, N/s.
    pub peak_force_rate_n_s: f64,
    /// Largest change of any applied joint torque between ticks, N·m.
    pub max_torque_step_nm: f64,
    /// Ticks spent in Contact (with a known controller state).
    pub contact_ticks: usize,
    /// Ticks whose controller state was known ([`ContactMeter::observe_mode`]).
    pub observed_ticks: usize,
    /// Every mode the controller entered and when, s (at most
    /// [`ContactMeter::MAX_TRANSITIONS`]).
    pub transitions: Vec<(f64, Mode)>,
    /// Transitions beyond the log's capacity.
    pub transitions_dropped: usize,
}

/// Accumulates [`ContactMetrics`]; see the module docs.
#[derive(Clone, Debug)]
pub struct ContactMeter {
    h_s: f64,
    normal_axis: usize,
    blend_s: f64,
    settle_s: f64,
    force_sq: f64,
    force_count: usize,
    tangential_sq: f64,
    last_force: Option<f64>,
    last_tau: Option<Vector5>,
    last_desired: f64,
    last_mode: Option<Mode>,
    excluded_until_s: f64,
    metrics: ContactMetrics,
}

impl ContactMeter {
    /// Capacity of the transition log.
    pub const MAX_TRANSITIONS: usize = 256;

    /// A meter for control period `h_s`, the surface normal `normal_axis`
    /// (0, 1 or 2), the controller's entry blend `blend_s` and the settling
    /// time `settle_s` left out after each force change.
    pub fn new(h_s: f64, normal_axis: usize, blend_s: f64, settle_s: f64) -> Self {
        Self {
            h_s,
            normal_axis: normal_axis.min(2),
            blend_s,
            settle_s,
            force_sq: 0.0,
            force_count: 0,
            tangential_sq: 0.0,
            last_force: None,
            last_tau: None,
            last_desired: 0.0,
            last_mode: None,
            excluded_until_s: 0.0,
            metrics: ContactMetrics {
                transitions: Vec::with_capacity(Self::MAX_TRANSITIONS),
                ..ContactMetrics::default()
            },
        }
    }

    /// The surface normal axis.
    pub fn normal_axis(&self) -> usize {
        self.normal_axis
    }

    /// One applied tick: the true normal force at its sensing instant, N,
    /// and the joint torques applied over it, N·m.
    pub fn observe_plant(&mut self, force_n: f64, tau_nm: &Vector5) {
        let m = &mut self.metrics;
        m.peak_force_n = m.peak_force_n.max(force_n);
        if let Some(last) = self.last_force {
            m.peak_force_rate_n_s = m.peak_force_rate_n_s.max((force_n - last).abs() / self.h_s);
        }
        self.last_force = Some(force_n);
        if let Some(last) = self.last_tau {
            m.max_torque_step_nm = m.max_torque_step_nm.max((tau_nm - last).amax());
        }
        self.last_tau = Some(*tau_nm);
    }

    /// One tick whose controller state is known: at `t_s`, the controller
    /// was in `mode` with the surgeon's desired normal force `desired_n`;
    /// the true normal force was `force_n`, the tip relative to the true
    /// heart point `tip_rel_heart_m` and the surgeon's setpoint
    /// `setpoint_m` (m, base frame).
    pub fn observe_mode(
        &mut self,
        t_s: f64,
        mode: Mode,
        desired_n: f64,
        force_n: f64,
        tip_rel_heart_m: [f64; 3],
        setpoint_m: [f64; 3],
    ) {
        let m = &mut self.metrics;
        m.observed_ticks += 1;
        if self.last_mode != Some(mode) {
            if m.transitions.len() < Self::MAX_TRANSITIONS {
                m.transitions.push((t_s, mode));
            } else {
                m.transitions_dropped += 1;
            }
            if mode == Mode::Contact {
                self.excluded_until_s = self
                    .excluded_until_s
                    .max(t_s + self.blend_s + self.settle_s);
            }
            self.last_mode = Some(mode);
        }
        if desired_n != self.last_desired {
            self.excluded_until_s = self.excluded_until_s.max(t_s + self.settle_s);
            self.last_desired = desired_n;
        }
        if mode == Mode::Contact {
            m.contact_ticks += 1;
            if t_s >= self.excluded_until_s {
                let e = force_n - desired_n;
                self.force_sq += e * e;
                self.force_count += 1;
            }
            let n = self.normal_axis;
            self.tangential_sq += (0..3)
                .filter(|i| *i != n)
                .map(|i| (tip_rel_heart_m[i] - setpoint_m[i]).powi(2))
                .sum::<f64>();
        }
    }

    /// The metrics so far.
    pub fn finish(mut self) -> ContactMetrics {
        let rms = |sum: f64, count: usize| {
            if count == 0 {
                0.0
            } else {
                (sum / count as f64).sqrt()
            }
        };
        self.metrics.normal_force_rms_n = rms(self.force_sq, self.force_count);
        self.metrics.tangential_tracking_rms_mm =
            1e3 * rms(self.tangential_sq, self.metrics.contact_ticks);
        self.metrics
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const H: f64 = 0.001;

    fn contact(meter: &mut ContactMeter, t: f64, desired: f64, force: f64, tip_x: f64) {
        meter.observe_mode(
            t,
            Mode::Contact,
            desired,
            force,
            [tip_x, 0.0, 0.0],
            [0.0; 3],
        );
    }

    #[test]
    fn force_error_is_left_out_after_entry_and_after_each_change() {
        let mut m = ContactMeter::new(H, 2, 0.1, 0.2);
        m.observe_mode(0.0, Mode::Free, 0.0, 0.0, [0.0; 3], [0.0; 3]);
        // Entered Contact at 1.0 s: excluded until 1.3 s.
        for k in 0..1000 {
            let t = 1.0 + k as f64 * H;
            let force = if t < 1.3 { 7.0 } else { 2.5 };
            contact(&mut m, t, 2.0, force, 0.0);
        }
        let r = m.clone().finish();
        assert!((r.normal_force_rms_n - 0.5).abs() < 1e-12, "{r:?}");
        // A change of the desired force at 2.0 s excludes 0.2 s after it.
        for k in 0..1000 {
            let t = 2.0 + k as f64 * H;
            let force = if t < 2.2 { 100.0 } else { 4.5 };
            contact(&mut m, t, 4.0, force, 0.0);
        }
        let r = m.finish();
        assert!((r.normal_force_rms_n - 0.5).abs() < 1e-12, "{r:?}");
        assert_eq!(r.contact_ticks, 2000);
        assert_eq!(r.observed_ticks, 2001);
        assert_eq!(r.transitions, vec![(0.0, Mode::Free), (1.0, Mode::Contact)]);
    }

    #[test]
    fn tangential_error_uses_the_tangential_axes_only() {
        let mut m = ContactMeter::new(H, 2, 0.0, 0.0);
        m.observe_mode(0.0, Mode::Contact, 1.0, 1.0, [0.003, 0.004, 9.0], [0.0; 3]);
        m.observe_mode(H, Mode::Free, 1.0, 1.0, [1.0, 1.0, 1.0], [0.0; 3]);
        let r = m.finish();
        assert!((r.tangential_tracking_rms_mm - 5.0).abs() < 1e-9, "{r:?}");
    }

    #[test]
    fn plant_peaks_and_steps() {
        let mut m = ContactMeter::new(H, 2, 0.0, 0.0);
        m.observe_plant(1.0, &Vector5::zeros());
        m.observe_plant(3.0, &Vector5::new(0.0, 0.5, 0.0, 0.0, 0.0));
        m.observe_plant(2.0, &Vector5::new(0.0, 0.1, 0.0, 0.0, 0.0));
        let r = m.finish();
        assert_eq!(r.peak_force_n, 3.0);
        assert!((r.peak_force_rate_n_s - 2000.0).abs() < 1e-9);
        assert!((r.max_torque_step_nm - 0.5).abs() < 1e-12);
    }

    #[test]
    fn the_transition_log_is_bounded() {
        let mut m = ContactMeter::new(H, 2, 0.0, 0.0);
        for k in 0..(ContactMeter::MAX_TRANSITIONS + 10) {
            let mode = if k % 2 == 0 { Mode::Free } else { Mode::Hold };
            m.observe_mode(k as f64 * H, mode, 0.0, 0.0, [0.0; 3], [0.0; 3]);
        }
        let r = m.finish();
        assert_eq!(r.transitions.len(), ContactMeter::MAX_TRANSITIONS);
        assert_eq!(r.transitions_dropped, 10);
    }
}
