//! The D2M2 robot model (`config/d2m2.toml`, `D2m2::from_file`):
//! `D2m2::from_toml_str`, including its error messages' key-path heuristic.
#![no_main]

use beatforce_d2m2::D2m2;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|bytes: &[u8]| {
    let Some(text) = beatforce_fuzz::text(bytes) else {
        return;
    };
    match D2m2::from_toml_str(text, "fuzz.toml") {
        Ok(model) => {
            // What every user of the model evaluates first.
            let home = model.home_rad();
            let _ = model.within_joint_limits(&home);
            let _ = model.clamp_to_joint_limits(&home);
        }
        Err(e) => beatforce_fuzz::assert_one_line(e),
    }
});
