//! The processes' settings files (`--config PATH`), each parser on the same
//! text: `Timeouts` (force-controller, davinci-tracker, heart-estimator),
//! the d2m2-driver's `DriverConfig` and the console's `ConsoleSettings`
//! (their binaries' own modules, compiled into this crate). The recorder's
//! and `beatforce session`'s files are private to their binaries and are
//! covered by proptest tests there (docs/FUZZING.md).
#![no_main]

use beatforce_fuzz::{assert_one_line, console_settings, driver_config, text};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|bytes: &[u8]| {
    let Some(text) = text(bytes) else { return };
    if let Err(e) = beatforce_app::Timeouts::from_toml(text, "fuzz.toml") {
        assert_one_line(e);
    }
    if let Err(e) = driver_config::DriverConfig::from_toml(text, "fuzz.toml") {
        assert_one_line(e);
    }
    match console_settings::ConsoleSettings::from_toml(text, "fuzz.toml") {
        Ok(s) => {
            let _ = s.timeouts();
            let _ = s.keyboard.tangential_axes();
        }
        Err(e) => assert_one_line(e),
    }
});
