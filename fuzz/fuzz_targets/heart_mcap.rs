//! Heart-motion recordings in MCAP (topic `/heart/point`): `beatforce heart
//! export`, and every `--heart F.mcap` / scenario `heart.source`
//! (`HeartSource::load`: parse, then smooth).
#![no_main]

use beatforce_heart::HeartTrack;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|bytes: &[u8]| {
    match HeartTrack::from_mcap(bytes) {
        Ok(track) => beatforce_fuzz::use_track(&track),
        Err(e) => beatforce_fuzz::assert_one_line(e),
    }
});
