//! What the driver applies when the controller's command is late: a pure
//! state machine, fed one event per real-time tick (the command of the tick
//! arrived before the next deadline, or it did not), with no clock of its
//! own (the caller passes the time) and no IPC.
//!
//! * **Arrived**: apply the command ([`Source::Command`]).
//! * **Missed**, fewer than `hold_after_missed` in a row: apply the last
//!   good command again ([`Source::RepeatLast`]) — a servo cycle of jitter
//!   must not jerk the arm. With no command yet there is nothing to repeat:
//!   hold.
//! * **Missed**, the `hold_after_missed`-th in a row and after: the hold
//!   torque ([`Source::Hold`]: gravity compensation plus joint damping
//!   `τ = g(q) − d·q̇`). With the default 3 at 0.7 ms the hold starts once
//!   commands have been missing for 3 periods (2.1 ms); 0 and 1 both hold
//!   at the first miss.
//! * **No usable command for `command_timeout_s`** (since the last one, or
//!   since the start): disable ([`Source::Disabled`]: zero torque,
//!   amplifiers off), and stay disabled for the rest of the session —
//!   a command arriving later is ignored (re-enabling is a deliberate
//!   operator action, a new session).

/// Where this tick's torque comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Source {
    /// The command answering this tick.
    Command,
    /// The last good command, again.
    RepeatLast,
    /// Zero torque plus joint damping.
    Hold,
    /// Zero torque, amplifiers off (latched).
    Disabled,
}

/// The miss / hold / disable policy (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct CommandPolicy {
    hold_after_missed: u32,
    timeout_ns: u64,
    /// Time of the last usable command (or of the start), ns.
    last_good_ns: u64,
    has_command: bool,
    consecutive_misses: u32,
    misses: u64,
    held: u64,
    disabled_at: Option<u64>,
}

impl CommandPolicy {
    /// The policy at the start of a run at time `start_ns` (no command yet).
    pub fn new(hold_after_missed: u32, command_timeout_s: f64, start_ns: u64) -> Self {
        Self {
            hold_after_missed,
            timeout_ns: (command_timeout_s * 1e9).round() as u64,
            last_good_ns: start_ns,
            has_command: false,
            consecutive_misses: 0,
            misses: 0,
            held: 0,
            disabled_at: None,
        }
    }

    /// The command of tick `step` arrived in time, at `now_ns`.
    pub fn arrived(&mut self, step: u64, now_ns: u64) -> Source {
        if self.disabled_at.is_some() {
            return Source::Disabled;
        }
        if now_ns.saturating_sub(self.last_good_ns) >= self.timeout_ns {
            // The loop itself stalled past the timeout: too late to trust.
            return self.disable(step);
        }
        self.last_good_ns = now_ns;
        self.has_command = true;
        self.consecutive_misses = 0;
        Source::Command
    }

    /// No command for tick `step` by its deadline, `now_ns`.
    pub fn missed(&mut self, step: u64, now_ns: u64) -> Source {
        self.misses += 1;
        if self.disabled_at.is_some() {
            return Source::Disabled;
        }
        self.consecutive_misses = self.consecutive_misses.saturating_add(1);
        if now_ns.saturating_sub(self.last_good_ns) >= self.timeout_ns {
            return self.disable(step);
        }
        if self.has_command && self.consecutive_misses < self.hold_after_missed {
            Source::RepeatLast
        } else {
            self.held += 1;
            Source::Hold
        }
    }

    fn disable(&mut self, step: u64) -> Source {
        self.disabled_at = Some(step);
        Source::Disabled
    }

    /// Deadline misses so far.
    pub fn misses(&self) -> u64 {
        self.misses
    }

    /// Ticks on the hold torque so far.
    pub fn held_steps(&self) -> u64 {
        self.held
    }

    /// The tick at which the robot was disabled, if it was.
    pub fn disabled_at(&self) -> Option<u64> {
        self.disabled_at
    }

    /// Whether the robot runs on anything but fresh commands now (for the
    /// heartbeat: `Degraded`).
    pub fn degraded(&self) -> bool {
        self.disabled_at.is_some()
            || (self.consecutive_misses > 0 && self.consecutive_misses >= self.hold_after_missed)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;
    const H: u64 = 700_000; // 0.7 ms

    #[test]
    fn commands_in_time_are_applied() {
        let mut p = CommandPolicy::new(3, 0.1, 0);
        for n in 0..1000 {
            assert_eq!(p.arrived(n, (n + 1) * H), Source::Command);
        }
        assert_eq!((p.misses(), p.held_steps(), p.disabled_at()), (0, 0, None));
        assert!(!p.degraded());
    }

    #[test]
    fn misses_repeat_then_hold_then_recover() {
        let mut p = CommandPolicy::new(3, 0.1, 0);
        assert_eq!(p.arrived(0, H), Source::Command);
        let mut t = H;
        let mut seen = Vec::new();
        for n in 1..=5 {
            t += H;
            seen.push(p.missed(n, t));
        }
        use Source::*;
        // Missing for 3 periods (2.1 ms): the 3rd miss holds.
        assert_eq!(seen, [RepeatLast, RepeatLast, Hold, Hold, Hold]);
        assert!(p.degraded());
        assert_eq!((p.misses(), p.held_steps()), (5, 3));
        // One command in time: back to normal, and the count starts again.
        t += H;
        assert_eq!(p.arrived(6, t), Command);
        assert!(!p.degraded());
        t += H;
        assert_eq!(p.missed(7, t), RepeatLast);
        assert_eq!(p.disabled_at(), None);
    }

    #[test]
    fn zero_or_one_hold_after_missed_holds_at_the_first_miss() {
        for n in [0, 1] {
            let mut p = CommandPolicy::new(n, 0.1, 0);
            assert_eq!(p.arrived(0, H), Source::Command);
            assert!(!p.degraded());
            assert_eq!(p.missed(1, 2 * H), Source::Hold, "{n}");
            assert!(p.degraded());
        }
    }

    #[test]
    fn no_command_yet_holds() {
        let mut p = CommandPolicy::new(3, 0.1, 0);
        assert_eq!(p.missed(0, H), Source::Hold);
        assert_eq!(p.held_steps(), 1);
    }

    #[test]
    fn silence_for_the_timeout_disables_for_good() {
        let mut p = CommandPolicy::new(3, 0.1, 5 * MS);
        assert_eq!(p.arrived(0, 6 * MS), Source::Command);
        // Misses until 100 ms after the last command (at 6 ms).
        let mut n = 1;
        let mut t = 6 * MS;
        let at = loop {
            t += H;
            match p.missed(n, t) {
                Source::Disabled => break n,
                Source::RepeatLast | Source::Hold => {}
                Source::Command => unreachable!(),
            }
            n += 1;
        };
        assert!(t - 6 * MS >= 100 * MS && t - 6 * MS < 100 * MS + H, "{t}");
        assert_eq!(p.disabled_at(), Some(at));
        assert_eq!(at, 143); // ⌈100 / 0.7⌉
        // Latched: neither commands nor more misses bring it back.
        assert_eq!(p.arrived(at + 1, t + H), Source::Disabled);
        assert_eq!(p.missed(at + 2, t + 2 * H), Source::Disabled);
        assert_eq!(p.arrived(at + 3, t + 3 * H), Source::Disabled);
        assert_eq!(p.disabled_at(), Some(at));
        assert!(p.degraded());
        assert_eq!(p.misses(), at + 1);
    }

    #[test]
    fn a_controller_that_never_answers_is_disabled_after_the_timeout() {
        let mut p = CommandPolicy::new(3, 0.1, 0);
        let mut n = 0;
        while p.missed(n, (n + 1) * H) != Source::Disabled {
            n += 1;
        }
        assert_eq!(p.disabled_at(), Some(n));
        assert_eq!(p.held_steps(), n); // every miss before held (nothing to repeat)
    }

    #[test]
    fn a_stalled_loop_does_not_trust_a_command_after_the_timeout() {
        let mut p = CommandPolicy::new(3, 0.1, 0);
        assert_eq!(p.arrived(0, H), Source::Command);
        assert_eq!(p.arrived(1, H + 200 * MS), Source::Disabled);
        assert_eq!(p.disabled_at(), Some(1));
    }
}
