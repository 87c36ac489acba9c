//! What the surgeon asks for, tick by tick: the [`ConsoleInput`] trait and
//! its scripted implementations (the scenario's contact task, or a TOML
//! timeline). The `console` process and the simulator's console-driven run
//! (a scenario's `[console]` table) use this one timeline model; keyboard
//! and gamepad inputs implement the same trait in the console app.
//!
//! ## The timeline format (TOML)
//!
//! A list of `[[event]]`s, each holding from its `t_s` until the next one
//! (piecewise constant). Keys: `t_s` (strictly increasing, ≥ 0),
//! `desired_force_n` (N per axis, |f| ≤ 10, positive pushes into the
//! tissue), `mode` (`no-change | idle | position | force | reset`),
//! `deadman`, `clutch`, and optionally the tip setpoint: `tip_setpoint_m`
//! (base frame, m, norm ≤ 1) or `tip_offset_m` (relative to the contact
//! origin, the tip at the robot's home posture; norm ≤ 1), not both; without
//! either the previous setpoint is kept (the first time: the origin).
//! Optional `ramp_s` (> 0): the setpoint moves linearly from the previous
//! one to this event's over `ramp_s` from `t_s` instead of jumping.

use crate::scenario::Scenario;
use serde::Deserialize;

pub use beatforce_control::ModeRequest;

/// A console script that cannot be used: one line naming the file, the
/// event and the key.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct ScriptError(pub String);

type Result<T> = std::result::Result<T, ScriptError>;

macro_rules! script_err {
    ($($t:tt)*) => { ScriptError(format!($($t)*)) };
}

/// The force limit a script may ask for per axis, N (the force guard's).
pub const MAX_FORCE_N: f64 = 10.0;
/// The largest tip setpoint a script may ask for, m (its norm).
pub const MAX_SETPOINT_M: f64 = 1.0;

/// One console frame: what the surgeon asks for at an instant.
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

/// The scenario's contact task: its desired force profile, mode Force,
/// deadman held, clutch off, the tip setpoint at the contact origin.
pub struct ScenarioScript {
    scenario: Scenario,
    origin_m: [f64; 3],
}

impl ScenarioScript {
    /// The task of `scenario`, the setpoint at `origin_m`.
    pub fn new(scenario: &Scenario, origin_m: [f64; 3]) -> Self {
        Self {
            scenario: scenario.clone(),
            origin_m,
        }
    }
}

impl ConsoleInput for ScenarioScript {
    fn command(&mut self, t_s: f64) -> ConsoleFrame {
        ConsoleFrame {
            desired_force_n: self.scenario.force_desired_n(t_s),
            mode: ModeRequest::Force,
            deadman: true,
            clutch: false,
            tip_setpoint_m: self.origin_m,
        }
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileShape {
    event: Vec<toml::Value>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct EventShape {
    t_s: f64,
    desired_force_n: [f64; 3],
    mode: String,
    deadman: bool,
    clutch: bool,
    tip_setpoint_m: Option<[f64; 3]>,
    tip_offset_m: Option<[f64; 3]>,
    ramp_s: Option<f64>,
}

/// The console scripts shipped in `config/console/`, compiled in so that a
/// bundled scenario's `[console] script` works from any directory.
pub const BUNDLED_SCRIPTS: &[(&str, &str)] = &[
    (
        "config/console/paper-contact-task.toml",
        include_str!("../../../config/console/paper-contact-task.toml"),
    ),
    (
        "config/console/contact-task.toml",
        include_str!("../../../config/console/contact-task.toml"),
    ),
];

/// The wire names of the mode requests a script may use.
pub const MODE_NAMES: [(&str, ModeRequest); 5] = [
    ("no-change", ModeRequest::NoChange),
    ("idle", ModeRequest::Idle),
    ("position", ModeRequest::Position),
    ("force", ModeRequest::Force),
    ("reset", ModeRequest::Reset),
];

/// A timeline: piecewise constant from each event's `t_s` on. Before the
/// first event: zero force, `idle`, deadman released, clutch off, the setpoint
/// at the origin.
#[derive(Debug, Clone, PartialEq)]
pub struct Timeline {
    events: Vec<(f64, ConsoleFrame)>,
    /// Per event: the ramp time and the setpoint it ramps from.
    ramps: Vec<(f64, [f64; 3])>,
    before: ConsoleFrame,
    next: usize,
}

fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

impl Timeline {
    /// Parses and validates a script (`file` names it in errors); an event
    /// without `tip_setpoint_m` keeps the previous one (the first: `origin_m`).
    pub fn from_toml(text: &str, file: &str, origin_m: [f64; 3]) -> Result<Self> {
        let shape: FileShape = toml::from_str(text)
            .map_err(|e| script_err!("{file}: {}", one_line(&e.to_string())))?;
        if shape.event.is_empty() {
            return Err(script_err!("{file}: no [[event]]"));
        }
        let before = ConsoleFrame {
            desired_force_n: [0.0; 3],
            mode: ModeRequest::Idle,
            deadman: false,
            clutch: false,
            tip_setpoint_m: origin_m,
        };
        let mut events = Vec::with_capacity(shape.event.len());
        let mut ramps = Vec::with_capacity(shape.event.len());
        let mut setpoint = origin_m;
        let mut last_t: Option<f64> = None;
        for (i, value) in shape.event.into_iter().enumerate() {
            let at = |key: &str, msg: String| script_err!("{file}: event {i}: {key} {msg}");
            let e: EventShape = value.try_into().map_err(|e: toml::de::Error| {
                script_err!("{file}: event {i}: {}", one_line(e.message()))
            })?;
            if !(e.t_s.is_finite() && e.t_s >= 0.0) {
                return Err(at("t_s", format!("= {} is out of range [0, inf)", e.t_s)));
            }
            if let Some(prev) = last_t
                && e.t_s <= prev
            {
                return Err(at(
                    "t_s",
                    format!("= {} must be later than the previous event's {prev}", e.t_s),
                ));
            }
            last_t = Some(e.t_s);
            for f in e.desired_force_n {
                if !(f.is_finite() && f.abs() <= MAX_FORCE_N) {
                    return Err(at(
                        "desired_force_n",
                        format!(
                            "= {:?} is out of range [-{MAX_FORCE_N}, {MAX_FORCE_N}] N per axis",
                            e.desired_force_n
                        ),
                    ));
                }
            }
            let mode = MODE_NAMES
                .iter()
                .find(|(n, _)| *n == e.mode)
                .map(|(_, m)| *m)
                .ok_or_else(|| {
                    at(
                        "mode",
                        format!(
                            "= \"{}\" is out of range {}",
                            e.mode,
                            MODE_NAMES.map(|(n, _)| n).join(" | ")
                        ),
                    )
                })?;
            let from = setpoint;
            if e.tip_setpoint_m.is_some() && e.tip_offset_m.is_some() {
                return Err(at(
                    "tip_offset_m",
                    "and tip_setpoint_m are exclusive".to_owned(),
                ));
            }
            if let Some(o) = e.tip_offset_m {
                let norm = (o[0] * o[0] + o[1] * o[1] + o[2] * o[2]).sqrt();
                if !(o.iter().all(|v| v.is_finite()) && norm <= MAX_SETPOINT_M) {
                    return Err(at(
                        "tip_offset_m",
                        format!("= {o:?} is out of range (norm at most {MAX_SETPOINT_M} m)"),
                    ));
                }
                setpoint = [0, 1, 2].map(|k| origin_m[k] + o[k]);
            }
            let ramp_s = e.ramp_s.unwrap_or(0.0);
            if !(ramp_s.is_finite() && (0.0..=3600.0).contains(&ramp_s)) {
                return Err(at(
                    "ramp_s",
                    format!("= {ramp_s} is out of range [0, 3600]"),
                ));
            }
            ramps.push((ramp_s, from));
            if let Some(p) = e.tip_setpoint_m {
                let norm = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
                if !(p.iter().all(|v| v.is_finite()) && norm <= MAX_SETPOINT_M) {
                    return Err(at(
                        "tip_setpoint_m",
                        format!("= {p:?} is out of range (norm at most {MAX_SETPOINT_M} m)"),
                    ));
                }
                setpoint = p;
            }
            events.push((
                e.t_s,
                ConsoleFrame {
                    desired_force_n: e.desired_force_n,
                    mode,
                    deadman: e.deadman,
                    clutch: e.clutch,
                    tip_setpoint_m: setpoint,
                },
            ));
        }
        Ok(Self {
            events,
            ramps,
            before,
            next: 0,
        })
    }

    /// The script `name_or_path`: a bundled one (by its path in the
    /// repository, [`BUNDLED_SCRIPTS`]), else the file at that path.
    pub fn load_text(name_or_path: &str) -> Result<String> {
        if let Some((_, text)) = BUNDLED_SCRIPTS.iter().find(|(n, _)| *n == name_or_path) {
            return Ok((*text).to_owned());
        }
        std::fs::read_to_string(name_or_path)
            .map_err(|e| script_err!("{name_or_path}: cannot read: {e}"))
    }

    /// Reads and parses the script at `path`.
    pub fn load(path: &std::path::Path, origin_m: [f64; 3]) -> Result<Self> {
        let shown = path.display().to_string();
        let text =
            std::fs::read_to_string(path).map_err(|e| script_err!("{shown}: cannot read: {e}"))?;
        Self::from_toml(&text, &shown, origin_m)
    }
}

impl ConsoleInput for Timeline {
    fn command(&mut self, t_s: f64) -> ConsoleFrame {
        // Times are non-decreasing: move forward only (O(1) per tick); a
        // step back (never in a session) starts over.
        if self.next > 0 && t_s < self.events[self.next - 1].0 {
            self.next = 0;
        }
        while self.next < self.events.len() && t_s >= self.events[self.next].0 {
            self.next += 1;
        }
        match self.next {
            0 => self.before,
            k => {
                let (t0, mut frame) = self.events[k - 1];
                let (ramp_s, from) = self.ramps[k - 1];
                if ramp_s > 0.0 && t_s < t0 + ramp_s {
                    let a = (t_s - t0) / ramp_s;
                    for (i, p) in frame.tip_setpoint_m.iter_mut().enumerate() {
                        *p = from[i] + a * (*p - from[i]);
                    }
                }
                frame
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const ORIGIN: [f64; 3] = [0.1, 0.2, 0.3];

    #[test]
    fn the_shipped_contact_task_is_paper_fig7s_command() {
        let text = include_str!("../../../config/console/paper-contact-task.toml");
        let mut script = Timeline::from_toml(text, "paper-contact-task.toml", ORIGIN).unwrap();
        let scenario = Scenario::bundled("paper-fig7").unwrap().unwrap();
        let ticks = (20.0 / scenario.control_period_s).round() as usize;
        for n in 0..=ticks {
            let t = crate::run::tick_time_s(&scenario, n);
            let f = script.command(t);
            assert_eq!(f.desired_force_n, scenario.force_desired_n(t), "t = {t}");
            assert_eq!(f.mode, ModeRequest::Force);
            assert!(f.deadman && !f.clutch);
            assert_eq!(f.tip_setpoint_m, ORIGIN);
        }
    }

    #[test]
    fn piecewise_constant_with_the_setpoint_kept() {
        let text = "[[event]]\nt_s = 0.5\ndesired_force_n = [1.0, 0.0, 0.0]\nmode = \"force\"\ndeadman = true\nclutch = false\ntip_setpoint_m = [0.0, 0.0, 0.5]\n\
                    [[event]]\nt_s = 1.0\ndesired_force_n = [2.0, 0.0, 0.0]\nmode = \"idle\"\ndeadman = false\nclutch = true\n";
        let mut s = Timeline::from_toml(text, "s.toml", ORIGIN).unwrap();
        let f = s.command(0.0);
        assert_eq!(
            (f.mode, f.deadman, f.tip_setpoint_m),
            (ModeRequest::Idle, false, ORIGIN)
        );
        assert_eq!(s.command(0.5).desired_force_n, [1.0, 0.0, 0.0]);
        let f = s.command(3.0);
        assert_eq!(f.desired_force_n, [2.0, 0.0, 0.0]);
        assert_eq!(
            f.tip_setpoint_m,
            [0.0, 0.0, 0.5],
            "kept from the previous event"
        );
        assert!(f.clutch && !f.deadman);
        assert_eq!(
            s.command(0.7).desired_force_n,
            [1.0, 0.0, 0.0],
            "a step back"
        );
    }

    #[test]
    fn offsets_and_ramps() {
        let text = "[[event]]\nt_s = 0.0\ndesired_force_n = [0.0, 0.0, 0.0]\nmode = \"position\"\ndeadman = true\nclutch = false\n\
                    [[event]]\nt_s = 1.0\ndesired_force_n = [0.0, 0.0, 2.0]\nmode = \"force\"\ndeadman = true\nclutch = false\ntip_offset_m = [0.01, 0.0, 0.0]\nramp_s = 2.0\n";
        let mut s = Timeline::from_toml(text, "s.toml", ORIGIN).unwrap();
        assert_eq!(s.command(0.5).tip_setpoint_m, ORIGIN);
        let mid = s.command(2.0).tip_setpoint_m;
        assert!((mid[0] - (ORIGIN[0] + 0.005)).abs() < 1e-12, "{mid:?}");
        let end = s.command(3.5).tip_setpoint_m;
        assert!((end[0] - (ORIGIN[0] + 0.01)).abs() < 1e-12);
        let both = text.replace(
            "ramp_s = 2.0",
            "ramp_s = 2.0\ntip_setpoint_m = [0.0, 0.0, 0.0]",
        );
        let err = Timeline::from_toml(&both, "s.toml", ORIGIN)
            .unwrap_err()
            .to_string();
        assert!(
            err.starts_with("s.toml: event 1: tip_offset_m and tip_setpoint_m"),
            "{err}"
        );
    }

    #[test]
    fn the_shipped_console_scripts_parse() {
        for (name, text) in BUNDLED_SCRIPTS {
            Timeline::from_toml(text, name, ORIGIN).unwrap();
        }
    }

    #[test]
    fn errors_name_the_file_the_event_and_the_key() {
        let ok = "t_s = 0.0\ndesired_force_n = [1.0, 0.0, 0.0]\nmode = \"force\"\ndeadman = true\nclutch = false\n";
        let two = |second: &str| format!("[[event]]\n{ok}[[event]]\n{second}");
        let ok = ok.replace("t_s = 0.0", "t_s = 1.0");
        let ok = ok.as_str();
        let cases = [
            (
                two(&ok.replace("t_s = 1.0", "t_s = 0.0")),
                "s.toml: event 1: t_s = 0 must be later",
            ),
            (
                two(&ok.replace("t_s = 1.0", "t_s = -1.0")),
                "s.toml: event 1: t_s = -1 is out of range",
            ),
            (
                two(&ok.replace("[1.0, 0.0, 0.0]", "[1.0, 10.5, 0.0]")),
                "s.toml: event 1: desired_force_n = [1.0, 10.5, 0.0] is out of range",
            ),
            (
                two(&ok.replace("\"force\"", "\"push\"")),
                "s.toml: event 1: mode = \"push\" is out of range no-change | idle",
            ),
            (
                two(&format!("{ok}tip_setpoint_m = [2.0, 0.0, 0.0]\n")),
                "s.toml: event 1: tip_setpoint_m = [2.0, 0.0, 0.0] is out of range",
            ),
            (
                two(&format!("{ok}surprise = 1\n")),
                "s.toml: event 1: unknown field `surprise`",
            ),
            (
                two(&ok.replace("deadman = true\n", "")),
                "s.toml: event 1: missing field `deadman`",
            ),
            ("other = 1\n".to_owned(), "s.toml: "),
            ("event = []\n".to_owned(), "s.toml: no [[event]]"),
        ];
        for (text, want) in cases {
            let err = Timeline::from_toml(&text, "s.toml", ORIGIN)
                .unwrap_err()
                .to_string();
            assert!(err.starts_with(want), "{err}\nwanted: {want}");
            assert!(!err.contains('\n'), "{err}");
        }
    }
}
