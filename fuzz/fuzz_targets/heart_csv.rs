//! Heart-motion recordings in CSV (`t,x,y,z`): `beatforce heart import`,
//! and every `--heart F.csv` / scenario `heart.source` of the simulator and
//! the session's processes (`HeartSource::load`: parse, then smooth).
#![no_main]

use beatforce_heart::HeartTrack;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|bytes: &[u8]| {
    match HeartTrack::from_csv(bytes) {
        Ok(track) => beatforce_fuzz::use_track(&track),
        Err(e) => beatforce_fuzz::assert_one_line(e),
    }
});
