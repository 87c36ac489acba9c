//! What the surgeon asks for, tick by tick. The timeline model (its TOML
//! format, parser and the scenario's contact task) lives in
//! `beatforce_sim::console`, shared with the simulator's console-driven
//! run (its `ConsoleInput` trait is the one every input implements:
//! script now, keyboard and gamepad next); this module re-exports it and
//! maps its mode requests to the wire's `beatforce_ipc::ModeRequest`.

use beatforce_ipc::ModeRequest;
pub use beatforce_sim::console::{ConsoleInput, ScenarioScript, Timeline};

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
