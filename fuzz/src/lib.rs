//! Helpers of the fuzz targets in `fuzz_targets/` (see docs/FUZZING.md).
//!
//! Each target feeds the fuzzer's bytes to the entry point the product's
//! command line or process uses, and checks the two promises of
//! ARCHITECTURE.md: bad input never panics (libFuzzer reports any panic or
//! abort as a crash), and a failure is one line of text as the command line
//! prints it.
//!
//! The settings files of two processes are parsed by modules of their
//! binaries (`apps/d2m2-driver/src/config.rs`, `apps/console/src/settings.rs`);
//! a binary cannot be a dependency, so this crate compiles those same source
//! files as modules of its own ([`driver_config`], [`console_settings`]):
//! the code fuzzed is the code the process runs. A change that makes one of
//! those files depend on another module of its binary breaks this build
//! loudly; the module then belongs in a library.

#[path = "../../apps/d2m2-driver/src/config.rs"]
pub mod driver_config;

#[path = "../../apps/console/src/settings.rs"]
#[allow(dead_code)]
pub mod console_settings;

/// Panics unless `error`, as the command line prints it
/// (`beatforce_app::one_line` of the error and its causes), is one line
/// with no control character (a carriage return or an escape sequence from
/// a hostile file would rewrite the terminal line).
pub fn assert_one_line(error: impl Into<anyhow::Error>) {
    let error = error.into();
    let shown = beatforce_app::one_line(&error);
    assert!(
        !shown.chars().any(char::is_control),
        "the error is not one line of text: {shown:?}"
    );
}

/// The text of a settings or script file, as the product reads it
/// (`std::fs::read_to_string`: a file that is not UTF-8 is refused before
/// any parsing), or `None` for bytes that are not UTF-8.
pub fn text(bytes: &[u8]) -> Option<&str> {
    std::str::from_utf8(bytes).ok()
}

/// What the product does with a heart track that parsed: `heart import` /
/// `export` write it in the other format, and `HeartSource::load` smooths it
/// (which may refuse it, with a one-line error) and samples the motion.
pub fn use_track(track: &beatforce_heart::HeartTrack) {
    use beatforce_heart::{HeartMotion, RecordedMotion, SmoothTrack};
    let _ = track.to_csv();
    if let Err(e) = track.to_mcap() {
        assert_one_line(e);
    }
    let smooth = match SmoothTrack::new(track) {
        Ok(s) => s,
        Err(e) => return assert_one_line(e),
    };
    let _ = smooth.truth_residual_m(track);
    let motion = RecordedMotion::with_smooth(track, smooth);
    // Time 0 is the recording's first sample; the loop repeats it forever.
    let span_s = track.span_s();
    for t_s in [0.0, 0.5 * span_s, 3.0 * span_s + 0.1] {
        let _ = motion.sample(t_s);
        let _ = motion.residual_m(t_s);
    }
}
