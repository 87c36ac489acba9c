//! What the surgeon asks for, tick by tick: the [`ConsoleInput`] trait and
//! its scripted implementations (the scenario's contact task, or a TOML
//! timeline). Keyboard and gamepad inputs will implement the same trait.

use anyhow::{Result, anyhow, bail};
use beatforce_ipc::ModeRequest;
use beatforce_sim::Scenario;
use serde::Deserialize;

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
}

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
        let shape: FileShape =
            toml::from_str(text).map_err(|e| anyhow!("{file}: {}", one_line(&e.to_string())))?;
        if shape.event.is_empty() {
            bail!("{file}: no [[event]]");
        }
        let before = ConsoleFrame {
            desired_force_n: [0.0; 3],
            mode: ModeRequest::Idle,
            deadman: false,
            clutch: false,
            tip_setpoint_m: origin_m,
        };
        let mut events = Vec::with_capacity(shape.event.len());
        let mut setpoint = origin_m;
        let mut last_t: Option<f64> = None;
        for (i, value) in shape.event.into_iter().enumerate() {
            let at = |key: &str, msg: String| anyhow!("{file}: event {i}: {key} {msg}");
            let e: EventShape = value.try_into().map_err(|e: toml::de::Error| {
                anyhow!("{file}: event {i}: {}", one_line(e.message()))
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
            before,
            next: 0,
        })
    }

    /// Reads and parses the script at `path`.
    pub fn load(path: &std::path::Path, origin_m: [f64; 3]) -> Result<Self> {
        let shown = path.display().to_string();
        let text =
            std::fs::read_to_string(path).map_err(|e| anyhow!("{shown}: cannot read: {e}"))?;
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
            k => self.events[k - 1].1,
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
            let t = beatforce_sim::tick_time_s(&scenario, n);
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
