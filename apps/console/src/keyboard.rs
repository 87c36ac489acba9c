//! The keyboard console: an interactive terminal console (ratatui +
//! crossterm) behind the same [`ConsoleInput`] trait as the scripts.
//!
//! ## Threads and sharing (lock-free)
//!
//! Two threads share one [`Shared`] block of atomics, nothing else:
//!
//! * the **terminal thread** ([`run_terminal`]) owns the terminal: raw mode,
//!   the alternate screen, key events (`crossterm::event::poll` with the time
//!   left to the next frame) and the screen, redrawn at `refresh_hz` (20 Hz);
//!   it applies each key to its [`Surgeon`] (plain state, unit-tested) and
//!   stores the result in the atomics;
//! * the **tick thread** (the process's main loop) never touches the
//!   terminal: per driver tick it loads the surgeon's request from the
//!   atomics, smooths the setpoint ([`Keyboard::command`]) and stores what
//!   the screen shows (setpoint, controller state, estimate) back.
//!
//! Key reading therefore never blocks the tick loop, and there is no lock
//! and no channel between the two (a torn read across fields only mixes two
//! consecutive key presses, each field itself is atomic).
//!
//! ## Surgeon's input
//!
//! Motion keys move the *master* by `key_step_mm` (5 mm); the tip target
//! moves by `motion_scale` (0.2) of it (1 mm), in the tangential plane
//! (the two axes other than the scenario's surface normal) and along the
//! normal, clamped to the workspace box around the home tip (±30 mm
//! tangential, [−20, +20] mm normal). While the clutch is engaged (or the
//! deadman is off) motion keys move the master only: the tip target stays
//! (re-indexing). The target is smoothed at the control rate by a
//! jerk-limited Ruckig trajectory (rsruckig, 3 DOF on the stack: the
//! instance is built once; `update` with stack-sized `DataArrayOrVec`s and
//! the calculator's preallocated buffers does not allocate — checked by the
//! counting-allocator test below; only its error path formats a message).

// Per-axis loops over fixed [_; 3] arrays and rsruckig's indexable vectors.
#![allow(clippy::needless_range_loop)]

use crate::settings::KeyboardSettings;
use beatforce_ipc::{
    ControllerMode, ControllerState, HeartEstimate, Liveness, ProcessState, fault,
};
use beatforce_sim::console::{ConsoleFrame, ConsoleInput, ModeRequest};
use crossterm::event::{self, Event, KeyCode, KeyEvent, KeyEventKind, KeyModifiers};
use ratatui::Frame;
use ratatui::layout::{Constraint, Layout};
use ratatui::style::{Color, Style};
use ratatui::text::{Line, Span};
use ratatui::widgets::{Block, Borders, Gauge, Paragraph};
use rsruckig::prelude::*;
use std::sync::atomic::{AtomicBool, AtomicU8, AtomicU32, AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// An `f64` in an `AtomicU64` (its bits).
#[derive(Default)]
pub struct AtomicF64(AtomicU64);

impl AtomicF64 {
    pub fn load(&self) -> f64 {
        f64::from_bits(self.0.load(Ordering::Relaxed))
    }
    pub fn store(&self, v: f64) {
        self.0.store(v.to_bits(), Ordering::Relaxed);
    }
}

/// No controller state (or estimate) received yet.
const NONE: u8 = u8::MAX;

/// Everything the two threads share: atomics only.
#[derive(Default)]
pub struct Shared {
    // surgeon → tick thread
    target_offset_m: [AtomicF64; 3],
    force_n: AtomicF64,
    mode: AtomicU8,
    deadman: AtomicBool,
    clutch: AtomicBool,
    /// The surgeon pressed `q` (or Ctrl-C).
    pub quit: AtomicBool,
    // tick thread → screen
    /// The tick loop has ended: the terminal thread restores the terminal.
    pub done: AtomicBool,
    ticks: AtomicU64,
    setpoint_offset_m: [AtomicF64; 3],
    ctrl_mode: AtomicU8,
    ctrl_faults: AtomicU32,
    desired_n: [AtomicF64; 3],
    measured_n: [AtomicF64; 3],
    est_std_m: AtomicF64,
    est_converged: AtomicU8,
    est_rate_hz: AtomicF64,
    est_age_ns: AtomicU64,
    /// Sensing instant of the newest controller state → its arrival here,
    /// ns; `u64::MAX`: unknown (lockstep, or none yet).
    state_age_ns: AtomicU64,
    /// A `ROBOT_*` value: the driver's last heartbeat.
    robot: AtomicU8,
}

/// No driver heartbeat yet.
const ROBOT_UNKNOWN: u8 = 0;
/// The driver runs normally: the robot applies the controller's torques.
const ROBOT_ENABLED: u8 = 1;
/// The driver reports `Degraded`: torque commands are missing, so it holds
/// the arm (gravity compensation plus damping) or has disabled it (brakes
/// on) for the rest of the session.
const ROBOT_DEGRADED: u8 = 2;
/// No driver heartbeat within the liveness deadline, or the driver ended.
const ROBOT_SILENT: u8 = 3;

/// The robot line of the screen for a `ROBOT_*` value.
fn robot_text(v: u8) -> &'static str {
    match v {
        ROBOT_ENABLED => "robot: ENABLED",
        ROBOT_DEGRADED => "robot: HOLD / DISABLED (no usable torque command: see the driver's log)",
        ROBOT_SILENT => "robot: DRIVER SILENT",
        _ => "robot: waiting for the driver",
    }
}

impl Shared {
    pub fn new() -> Self {
        let s = Self::default();
        s.ctrl_mode.store(NONE, Ordering::Relaxed);
        s.est_converged.store(NONE, Ordering::Relaxed);
        s.state_age_ns.store(u64::MAX, Ordering::Relaxed);
        s.store_request(&Surgeon::default());
        s
    }

    fn store_request(&self, s: &Surgeon) {
        for (a, v) in self.target_offset_m.iter().zip(s.target_offset_m) {
            a.store(v);
        }
        self.force_n.store(s.force_n);
        self.mode.store(mode_index(s.mode), Ordering::Relaxed);
        self.deadman.store(s.deadman, Ordering::Relaxed);
        self.clutch.store(s.clutch, Ordering::Relaxed);
    }

    /// The controller's newest state (tick thread), `age_ns` after the
    /// sensing instant it answers (`None`: unknown).
    pub fn store_controller(&self, c: &ControllerState, age_ns: Option<u64>) {
        self.state_age_ns
            .store(age_ns.unwrap_or(u64::MAX), Ordering::Relaxed);
        self.ctrl_mode.store(c.mode, Ordering::Relaxed);
        self.ctrl_faults.store(c.fault_bits, Ordering::Relaxed);
        for k in 0..3 {
            self.desired_n[k].store(c.desired_force_n[k]);
            self.measured_n[k].store(c.measured_force_n[k]);
        }
    }

    /// The driver's liveness and last reported state (tick thread).
    pub fn store_robot(&self, liveness: Liveness, reported: Option<ProcessState>) {
        let v = match (liveness, reported) {
            (Liveness::Alive, Some(ProcessState::Degraded)) => ROBOT_DEGRADED,
            (Liveness::Alive, Some(ProcessState::Running)) => ROBOT_ENABLED,
            (Liveness::Alive, _) => ROBOT_UNKNOWN,
            (Liveness::Stale { .. } | Liveness::Dead, None) => ROBOT_UNKNOWN,
            (Liveness::Stale { .. } | Liveness::Dead, Some(_)) => ROBOT_SILENT,
        };
        self.robot.store(v, Ordering::Relaxed);
    }

    /// The estimator's newest estimate (tick thread).
    pub fn store_estimate(&self, e: &HeartEstimate) {
        self.est_std_m.store(e.position_std_m);
        self.est_converged.store(e.converged, Ordering::Relaxed);
        self.est_rate_hz.store(e.heart_rate_hz);
        self.est_age_ns
            .store(e.newest_measurement_age_ns, Ordering::Relaxed);
    }
}

const MODES: [ModeRequest; 3] = [ModeRequest::Idle, ModeRequest::Position, ModeRequest::Force];

fn mode_index(m: ModeRequest) -> u8 {
    MODES.iter().position(|x| *x == m).unwrap_or(0) as u8
}

/// A key the console understands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Key {
    /// Tangential motion: axis 0 or 1 of the plane, sign.
    Tangential(usize, i8),
    /// Along the surface normal, sign.
    Normal(i8),
    Engage,
    Leave,
    ForceUp,
    ForceDown,
    Clutch,
    Deadman,
    Quit,
}

impl Key {
    /// The console's key for a terminal key event (presses only).
    pub fn from_event(k: &KeyEvent) -> Option<Self> {
        if k.kind == KeyEventKind::Release {
            return None;
        }
        if k.modifiers.contains(KeyModifiers::CONTROL) && k.code == KeyCode::Char('c') {
            return Some(Key::Quit);
        }
        Some(match k.code {
            KeyCode::Right | KeyCode::Char('D') => Key::Tangential(0, 1),
            KeyCode::Left | KeyCode::Char('a' | 'A') => Key::Tangential(0, -1),
            KeyCode::Up | KeyCode::Char('w' | 'W') => Key::Tangential(1, 1),
            KeyCode::Down | KeyCode::Char('s' | 'S') => Key::Tangential(1, -1),
            KeyCode::PageUp | KeyCode::Char('r' | 'R') => Key::Normal(1),
            KeyCode::PageDown | KeyCode::Char('f' | 'F') => Key::Normal(-1),
            KeyCode::Char('c') => Key::Engage,
            KeyCode::Char('x') => Key::Leave,
            KeyCode::Char('+' | '=') => Key::ForceUp,
            KeyCode::Char('-' | '_') => Key::ForceDown,
            KeyCode::Char(' ') => Key::Clutch,
            KeyCode::Char('d') => Key::Deadman,
            KeyCode::Char('q') | KeyCode::Esc => Key::Quit,
            _ => return None,
        })
    }
}

/// The surgeon's side of the console: what the keys have asked for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Surgeon {
    /// Tip target relative to the home tip, base frame, m.
    pub target_offset_m: [f64; 3],
    /// Master position (moves with every motion key, clutched or not), m.
    pub master_m: [f64; 3],
    /// Desired force along the normal, N.
    pub force_n: f64,
    pub mode: ModeRequest,
    pub deadman: bool,
    pub clutch: bool,
}

impl Default for Surgeon {
    fn default() -> Self {
        Self {
            target_offset_m: [0.0; 3],
            master_m: [0.0; 3],
            force_n: 0.0,
            // Follow in position as soon as the deadman is held (the
            // controller leaves Hold only on a Position request).
            mode: ModeRequest::Position,
            deadman: false,
            clutch: false,
        }
    }
}

impl Surgeon {
    /// Applies one key; true when it asks to quit.
    pub fn apply(&mut self, key: Key, s: &KeyboardSettings) -> bool {
        let step_m = s.key_step_mm * 1e-3;
        let mut motion = |axis: usize, sign: i8, lo_m: f64, hi_m: f64| {
            let d = f64::from(sign) * step_m;
            self.master_m[axis] += d;
            if self.deadman && !self.clutch {
                let t = self.target_offset_m[axis] + s.motion_scale * d;
                self.target_offset_m[axis] = t.clamp(lo_m, hi_m);
            }
        };
        let tan_m = s.tangential_limit_mm * 1e-3;
        match key {
            Key::Tangential(i, sign) => motion(s.tangential_axes()[i], sign, -tan_m, tan_m),
            Key::Normal(sign) => motion(
                s.normal_axis,
                sign,
                s.normal_limits_mm[0] * 1e-3,
                s.normal_limits_mm[1] * 1e-3,
            ),
            Key::Engage => self.mode = ModeRequest::Force,
            Key::Leave => self.mode = ModeRequest::Position,
            Key::ForceUp => self.force_n = (self.force_n + s.force_step_n).min(s.max_force_n),
            Key::ForceDown => self.force_n = (self.force_n - s.force_step_n).max(0.0),
            Key::Clutch => self.clutch = !self.clutch,
            Key::Deadman => self.deadman = !self.deadman,
            Key::Quit => return true,
        }
        false
    }
}

/// The tick side: the surgeon's request (from [`Shared`]) smoothed by a
/// jerk-limited trajectory into one [`ConsoleFrame`] per tick.
pub struct Keyboard<'a> {
    shared: &'a Shared,
    origin_m: [f64; 3],
    normal_axis: usize,
    period_s: f64,
    otg: Ruckig<3, ThrowErrorHandler>,
    input: InputParameter<3>,
    output: OutputParameter<3>,
    last_t_s: Option<f64>,
}

impl<'a> Keyboard<'a> {
    /// Built once (every allocation of the smoothing happens here).
    pub fn new(
        shared: &'a Shared,
        origin_m: [f64; 3],
        s: &KeyboardSettings,
        period_s: f64,
    ) -> Self {
        let mut input = InputParameter::new(None);
        for k in 0..3 {
            input.current_position[k] = origin_m[k];
            input.target_position[k] = origin_m[k];
            input.max_velocity[k] = s.max_velocity_m_s;
            input.max_acceleration[k] = s.max_acceleration_m_s2;
            input.max_jerk[k] = s.max_jerk_m_s3;
        }
        Self {
            shared,
            origin_m,
            normal_axis: s.normal_axis,
            period_s,
            otg: Ruckig::new(None, period_s),
            input,
            output: OutputParameter::new(None),
            last_t_s: None,
        }
    }

    fn smooth_once(&mut self) {
        match self.otg.update(&self.input, &mut self.output) {
            Ok(RuckigResult::Working | RuckigResult::Finished) => {
                self.output.pass_to_input(&mut self.input);
            }
            // Never with valid limits: stop where the setpoint is (no jump).
            _ => {
                for k in 0..3 {
                    self.input.current_velocity[k] = 0.0;
                    self.input.current_acceleration[k] = 0.0;
                }
            }
        }
    }
}

impl ConsoleInput for Keyboard<'_> {
    fn command(&mut self, t_s: f64) -> ConsoleFrame {
        let sh = self.shared;
        for k in 0..3 {
            self.input.target_position[k] = self.origin_m[k] + sh.target_offset_m[k].load();
        }
        // One trajectory step per control period elapsed (real-time ticks
        // may be skipped), at least one, at most 10.
        let steps = match self.last_t_s {
            Some(last) => (((t_s - last) / self.period_s).round() as i64).clamp(1, 10),
            None => 1,
        };
        self.last_t_s = Some(t_s);
        for _ in 0..steps {
            self.smooth_once();
        }
        let mut setpoint = [0.0; 3];
        for (k, p) in setpoint.iter_mut().enumerate() {
            *p = self.input.current_position[k];
            sh.setpoint_offset_m[k].store(*p - self.origin_m[k]);
        }
        let mut force = [0.0; 3];
        force[self.normal_axis] = sh.force_n.load();
        sh.ticks.fetch_add(1, Ordering::Relaxed);
        ConsoleFrame {
            desired_force_n: force,
            mode: MODES[usize::from(sh.mode.load(Ordering::Relaxed)).min(2)],
            deadman: sh.deadman.load(Ordering::Relaxed),
            clutch: sh.clutch.load(Ordering::Relaxed),
            tip_setpoint_m: setpoint,
        }
    }
}

/// Restores the terminal when dropped: every exit path of the terminal
/// thread (normal end, error, unwinding). ratatui's panic hook restores it
/// on a panic too.
struct TerminalGuard;

impl Drop for TerminalGuard {
    fn drop(&mut self) {
        ratatui::restore();
    }
}

/// What the screen shows besides the live state.
pub struct ScreenInfo {
    pub prefix: String,
    pub recording: Option<String>,
    pub settings: KeyboardSettings,
}

/// The terminal thread: keys in, screen out at `refresh_hz`, until the
/// surgeon quits or the tick loop is done. Restores the terminal on every
/// exit path.
pub fn run_terminal(shared: &Shared, info: &ScreenInfo) -> std::io::Result<()> {
    let mut terminal = ratatui::try_init()?;
    let _guard = TerminalGuard;
    let mut surgeon = Surgeon::default();
    shared.store_request(&surgeon);
    let frame_dt = Duration::from_secs_f64(1.0 / info.settings.refresh_hz);
    let mut next_frame = Instant::now();
    loop {
        if shared.done.load(Ordering::Relaxed) || shared.quit.load(Ordering::Relaxed) {
            return Ok(());
        }
        let now = Instant::now();
        if now >= next_frame {
            terminal.draw(|f| draw(f, shared, &surgeon, info))?;
            next_frame = now + frame_dt;
        }
        let wait = next_frame.saturating_duration_since(Instant::now());
        if event::poll(wait)?
            && let Event::Key(k) = event::read()?
            && let Some(key) = Key::from_event(&k)
        {
            {
                if surgeon.apply(key, &info.settings) {
                    shared.quit.store(true, Ordering::Relaxed);
                }
                shared.store_request(&surgeon);
                // Show the key's effect at once.
                next_frame = Instant::now();
            }
        }
    }
}

/// The screen name of a controller mode.
pub fn mode_name(m: ControllerMode) -> &'static str {
    match m {
        ControllerMode::Idle => "IDLE",
        ControllerMode::Position => "FREE (position)",
        ControllerMode::Force => "FORCE (constant-force law)",
        ControllerMode::Approach => "APPROACH",
        ControllerMode::Contact => "CONTACT",
        ControllerMode::Retract => "RETRACT",
        ControllerMode::Hold => "HOLD",
        ControllerMode::GuardRetract => "GUARD RETRACT",
        ControllerMode::GuardHold => "GUARD HOLD",
        ControllerMode::Fault => "FAULT",
    }
}

fn request_name(m: ModeRequest) -> &'static str {
    match m {
        ModeRequest::Force => "FORCE (engage contact)",
        ModeRequest::Position => "POSITION (follow; leaves contact)",
        ModeRequest::Idle => "IDLE",
        ModeRequest::NoChange => "NO CHANGE",
        ModeRequest::Reset => "RESET",
    }
}

const FAULT_NAMES: [(u32, &str); 7] = [
    (fault::JOINT_STATE, "JOINT_STATE"),
    (fault::WRENCH, "WRENCH"),
    (fault::HEART_ESTIMATE, "HEART_ESTIMATE"),
    (fault::CONSOLE, "CONSOLE"),
    (fault::DEADMAN, "DEADMAN"),
    (fault::FORCE_GUARD, "FORCE_GUARD"),
    (fault::PEER, "PEER"),
];

const AXES: [&str; 3] = ["x", "y", "z"];
/// Full scale of the force bars, N.
const BAR_FULL_N: f64 = 10.0;

fn draw(f: &mut Frame, sh: &Shared, s: &Surgeon, info: &ScreenInfo) {
    let rows = Layout::vertical([
        Constraint::Length(3), // deadman
        Constraint::Length(6), // modes and requests
        Constraint::Length(8), // force bars
        Constraint::Length(5), // setpoint, estimate, latency
        Constraint::Length(4), // robot; faults, recording
        Constraint::Min(5),    // keys
    ])
    .split(f.area());

    let (dm_text, dm_style) = if s.deadman {
        (
            "DEADMAN ON  ·  the robot follows",
            Style::new().fg(Color::Black).bg(Color::Green).bold(),
        )
    } else {
        (
            "DEADMAN OFF  ·  robot not following (press d)",
            Style::new().fg(Color::White).bg(Color::Red).bold(),
        )
    };
    f.render_widget(
        Paragraph::new(Line::from(dm_text).centered())
            .style(dm_style)
            .block(Block::new().borders(Borders::ALL)),
        rows[0],
    );

    let mode = sh.ctrl_mode.load(Ordering::Relaxed);
    let mode_text = if mode == NONE {
        "— (no controller state yet)"
    } else {
        ControllerMode::from_wire(mode).map_or("?", mode_name)
    };
    let clutch = if s.clutch {
        Span::styled(
            "CLUTCH ENGAGED (re-indexing)",
            Style::new().fg(Color::Yellow).bold(),
        )
    } else {
        Span::raw("clutch off")
    };
    let status = vec![
        Line::from(vec![
            Span::raw("controller mode: "),
            Span::styled(mode_text, Style::new().bold()),
        ]),
        Line::from(format!("requested mode: {}", request_name(s.mode))),
        Line::from(format!(
            "requested force {:.1} N along the normal ({})",
            s.force_n, AXES[info.settings.normal_axis]
        )),
        Line::from(vec![
            clutch,
            Span::raw(format!("   ·   ticks {}", sh.ticks.load(Ordering::Relaxed))),
        ]),
    ];
    f.render_widget(
        Paragraph::new(status).block(
            Block::new()
                .borders(Borders::ALL)
                .title(format!(" beatforce console · session {} ", info.prefix)),
        ),
        rows[1],
    );

    let bars = Layout::vertical([Constraint::Length(1); 6])
        .split(Block::new().borders(Borders::ALL).inner(rows[2]));
    f.render_widget(
        Block::new()
            .borders(Borders::ALL)
            .title(" force per axis (bars: 0–10 N) "),
        rows[2],
    );
    for k in 0..3 {
        let des = sh.desired_n[k].load();
        let meas = sh.measured_n[k].load();
        for (j, (what, v, color)) in [
            ("desired ", des, Color::Cyan),
            ("measured", meas, Color::Magenta),
        ]
        .into_iter()
        .enumerate()
        {
            let ratio = if v.is_finite() {
                (v.abs() / BAR_FULL_N).clamp(0.0, 1.0)
            } else {
                0.0
            };
            f.render_widget(
                Gauge::default()
                    .gauge_style(Style::new().fg(color))
                    .ratio(ratio)
                    .label(format!("{} {what} {v:+6.2} N", AXES[k])),
                bars[2 * k + j],
            );
        }
    }

    let sp = [0, 1, 2].map(|k| sh.setpoint_offset_m[k].load() * 1e3);
    let tg = s.target_offset_m.map(|v| v * 1e3);
    let conv = match sh.est_converged.load(Ordering::Relaxed) {
        NONE => "no estimate yet".to_owned(),
        c => {
            let hz = sh.est_rate_hz.load();
            let rate = if hz > 0.0 {
                format!("heart rate {:.0} bpm", hz * 60.0)
            } else {
                "heart rate not modelled".to_owned()
            };
            format!(
                "{rate} · position_std {:.3} mm · {}",
                sh.est_std_m.load() * 1e3,
                if c == 1 { "converged" } else { "NOT converged" }
            )
        }
    };
    let latency = match sh.state_age_ns.load(Ordering::Relaxed) {
        u64::MAX => "controller state: — (none yet, or lockstep)".to_owned(),
        ns => format!("controller state {:.2} ms after sensing", ns as f64 * 1e-6),
    };
    let tracking = match sh.est_converged.load(Ordering::Relaxed) {
        NONE => String::new(),
        _ => format!(
            " · newest tracking frame {:.0} ms old (predicted across)",
            sh.est_age_ns.load(Ordering::Relaxed) as f64 * 1e-6
        ),
    };
    f.render_widget(
        Paragraph::new(vec![
            Line::from(format!(
                "tip setpoint (mm from home): x {:+6.2} y {:+6.2} z {:+6.2}   target x {:+6.2} y {:+6.2} z {:+6.2}",
                sp[0], sp[1], sp[2], tg[0], tg[1], tg[2]
            )),
            Line::from(format!("heart estimate: {conv}")),
            Line::from(format!("latency: {latency}{tracking}")),
        ])
        .block(Block::new().borders(Borders::ALL)),
        rows[3],
    );

    let bits = sh.ctrl_faults.load(Ordering::Relaxed);
    let faults: Vec<&str> = FAULT_NAMES
        .iter()
        .filter(|(b, _)| bits & b != 0)
        .map(|(_, n)| *n)
        .collect();
    let faults = if faults.is_empty() {
        "none".to_owned()
    } else {
        faults.join(" ")
    };
    f.render_widget(
        Paragraph::new(vec![
            Line::from(robot_text(sh.robot.load(Ordering::Relaxed))),
            Line::from(format!(
                "faults: {faults}   ·   recording: {}",
                info.recording.as_deref().unwrap_or("(not given)")
            )),
        ])
        .block(Block::new().borders(Borders::ALL)),
        rows[4],
    );

    let st = &info.settings;
    f.render_widget(
        Paragraph::new(vec![
            Line::from(format!(
                "arrows / w a s (Shift-D: right): move tangentially · PgUp/PgDn or r/f: along the normal · 1 key = {} mm master = {:.1} mm tip",
                st.key_step_mm,
                st.key_step_mm * st.motion_scale
            )),
            Line::from(format!(
                "c: engage contact · x: follow / leave contact · +/-: force ±{} N (0–{} N) · space: clutch · d: deadman · q: quit",
                st.force_step_n, st.max_force_n
            )),
        ])
        .block(Block::new().borders(Borders::ALL).title(" keys ")),
        rows[5],
    );
}

#[cfg(test)]
mod tests {
    use super::*;
    use beatforce_testkit::{CountingAllocator, measured};

    #[global_allocator]
    static GLOBAL: CountingAllocator = CountingAllocator;

    fn settings() -> KeyboardSettings {
        KeyboardSettings::default()
    }

    #[test]
    fn keys_scale_clamp_clutch_and_deadman() {
        let s = settings();
        let mut u = Surgeon::default();
        u.apply(Key::Tangential(0, 1), &s);
        assert_eq!(u.target_offset_m, [0.0; 3], "deadman off: no motion");
        u.apply(Key::Deadman, &s);
        u.apply(Key::Tangential(0, 1), &s);
        assert!((u.target_offset_m[0] - 0.001).abs() < 1e-12, "5 mm × 0.2");
        u.apply(Key::Clutch, &s);
        u.apply(Key::Tangential(0, 1), &s);
        assert!((u.target_offset_m[0] - 0.001).abs() < 1e-12, "clutched");
        assert!((u.master_m[0] - 0.015).abs() < 1e-12, "the master moved");
        u.apply(Key::Clutch, &s);
        for _ in 0..100 {
            u.apply(Key::Tangential(1, -1), &s);
            u.apply(Key::Normal(1), &s);
        }
        assert!((u.target_offset_m[1] + 0.030).abs() < 1e-12);
        assert!((u.target_offset_m[2] - 0.020).abs() < 1e-12);
        for _ in 0..4 {
            u.apply(Key::ForceUp, &s);
        }
        assert_eq!(u.force_n, 2.0);
        for _ in 0..40 {
            u.apply(Key::ForceUp, &s);
        }
        assert_eq!(u.force_n, 8.0);
        for _ in 0..40 {
            u.apply(Key::ForceDown, &s);
        }
        assert_eq!(u.force_n, 0.0);
        u.apply(Key::Engage, &s);
        assert_eq!(u.mode, ModeRequest::Force);
        u.apply(Key::Leave, &s);
        assert_eq!(u.mode, ModeRequest::Position);
        assert!(u.apply(Key::Quit, &s));
    }

    #[test]
    fn the_setpoint_is_smooth_and_the_tick_does_not_allocate() {
        let s = settings();
        let shared = Shared::new();
        let origin = [0.1, 0.2, 0.3];
        let h = 0.0007;
        let mut kb = Keyboard::new(&shared, origin, &s, h);
        let mut u = Surgeon::default();
        u.apply(Key::Deadman, &s);
        for _ in 0..10 {
            u.apply(Key::Tangential(0, 1), &s);
        }
        u.apply(Key::ForceUp, &s);
        shared.store_request(&u);
        let mut prev = origin;
        let mut max_step = 0.0f64;
        let (last, ops) = measured(|| {
            let mut last = kb.command(0.0);
            for n in 1..5000 {
                last = kb.command(n as f64 * h);
                max_step = max_step.max((last.tip_setpoint_m[0] - prev[0]).abs());
                prev = last.tip_setpoint_m;
            }
            last
        });
        assert_eq!(ops, 0, "heap operations in 5000 ticks");
        assert!((last.tip_setpoint_m[0] - 0.110).abs() < 1e-9, "{last:?}");
        assert!(max_step <= s.max_velocity_m_s * h * 1.0001, "{max_step}");
        assert_eq!(last.desired_force_n[s.normal_axis], 0.5);
        assert!(last.deadman && !last.clutch);
    }

    #[test]
    fn the_robot_line_follows_the_drivers_heartbeat() {
        let sh = Shared::new();
        let line = |sh: &Shared| robot_text(sh.robot.load(Ordering::Relaxed));
        assert_eq!(line(&sh), "robot: waiting for the driver");
        sh.store_robot(Liveness::Alive, Some(ProcessState::Running));
        assert_eq!(line(&sh), "robot: ENABLED");
        sh.store_robot(Liveness::Alive, Some(ProcessState::Degraded));
        assert!(
            line(&sh).starts_with("robot: HOLD / DISABLED"),
            "{}",
            line(&sh)
        );
        sh.store_robot(Liveness::Stale { since_ns: 0 }, Some(ProcessState::Running));
        assert_eq!(line(&sh), "robot: DRIVER SILENT");
        sh.store_robot(Liveness::Dead, Some(ProcessState::Stopping));
        assert_eq!(line(&sh), "robot: DRIVER SILENT");
    }
}
