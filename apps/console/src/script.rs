//! What the surgeon asks for, tick by tick. The timeline model (its TOML
//! format, parser and the scenario's contact task) lives in
//! `beatforce_sim::console`, shared with the simulator's console-driven
//! run; this module re-exports it and adapts its frames to the wire's
//! `beatforce_ipc::ModeRequest`. Keyboard and gamepad inputs will implement
//! the same trait.

use beatforce_ipc::ModeRequest;
pub use beatforce_sim::console::{ScenarioScript, Timeline};

/// One console frame with the wire's mode request.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConsoleFrame {
    /// Desired contact force, base frame, N.
    pub desired_force_n: [f64; 3],
    /// The mode request.
    pub mode: ModeRequest,
    /// Deadman switch held.
    pub deadman: bool,
    /// Clutch engaged.
    pub clutch: bool,
    /// Tip position setpoint, base frame, m.
    pub tip_setpoint_m: [f64; 3],
}

/// A source of console frames (script, keyboard, gamepad, …).
pub trait ConsoleInput {
    /// The frame at science time `t_s` (called once per tick, `t_s`
    /// non-decreasing). Must not allocate.
    fn command(&mut self, t_s: f64) -> ConsoleFrame;
}

/// The libs' mode request on the wire.
pub fn to_wire(mode: beatforce_sim::console::ModeRequest) -> ModeRequest {
    use beatforce_sim::console::ModeRequest as M;
    match mode {
        M::NoChange => ModeRequest::NoChange,
        M::Idle => ModeRequest::Idle,
        M::Position => ModeRequest::Position,
        M::Force => ModeRequest::Force,
        M::Reset => ModeRequest::Reset,
    }
}

impl<T: beatforce_sim::console::ConsoleInput> ConsoleInput for T {
    fn command(&mut self, t_s: f64) -> ConsoleFrame {
        let f = beatforce_sim::console::ConsoleInput::command(self, t_s);
        ConsoleFrame {
            desired_force_n: f.desired_force_n,
            mode: to_wire(f.mode),
            deadman: f.deadman,
            clutch: f.clutch,
            tip_setpoint_m: f.tip_setpoint_m,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use beatforce_sim::console::MODE_NAMES;

    #[test]
    fn every_script_mode_maps_to_its_wire_name() {
        for (name, m) in MODE_NAMES {
            let wire = to_wire(m);
            assert_eq!(format!("{wire:?}").to_lowercase(), name.replace('-', ""));
        }
    }
}
