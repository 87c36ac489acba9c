//! Console scripts (`console --script PATH`, a scenario's `[console]
//! script`, the session file's `console_script`): `Timeline::from_toml`,
//! then the frames the console publishes tick by tick.
#![no_main]

use beatforce_sim::console::{ConsoleInput, Timeline};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|bytes: &[u8]| {
    let Some(text) = beatforce_fuzz::text(bytes) else {
        return;
    };
    match Timeline::from_toml(text, "fuzz.toml", [0.4, 0.0, 0.1]) {
        Ok(mut timeline) => {
            // Non-decreasing times, as the console's ticks.
            for i in 0..64 {
                let _ = timeline.command(f64::from(i) * 0.25);
            }
            let _ = timeline.command(1e9);
        }
        Err(e) => beatforce_fuzz::assert_one_line(e),
    }
});
