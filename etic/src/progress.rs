//! Progress on stderr: on a terminal one status line, redrawn in place, unless the user asked for
//! quiet; a pipe or a log file sees nothing of it, except from a long batch command (a campaign
//! under GNU parallel or Slurm) that asks for log lines: one plain line every few seconds.

use std::io::{IsTerminal, Write};
use std::time::{Duration, Instant};

/// Least time between two redraws: a terminal needs no more, and a slow one would lag.
const REDRAW: Duration = Duration::from_millis(100);

/// Where the status goes.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Mode {
    Off,
    /// Redrawn in place on a terminal.
    Terminal,
    /// A whole line every so often, for a log.
    Log(Duration),
}

/// A status line on stderr.
#[derive(Debug)]
pub struct StatusLine {
    mode: Mode,
    drawn: bool,
    last: Option<Instant>,
}

impl StatusLine {
    /// A status line, drawn only if stderr is a terminal and `quiet` is false.
    pub fn new(quiet: bool) -> Self {
        let terminal = std::io::stderr().is_terminal();
        Self::in_mode(if !quiet && terminal {
            Mode::Terminal
        } else {
            Mode::Off
        })
    }

    /// A status line on a terminal, and where stderr is not one a whole line at most `every`
    /// (the first after that long, so a short run writes none): nothing when `quiet`.
    pub fn with_log_lines(quiet: bool, every: Duration) -> Self {
        let terminal = std::io::stderr().is_terminal();
        Self::in_mode(match (quiet, terminal) {
            (true, _) => Mode::Off,
            (false, true) => Mode::Terminal,
            (false, false) => Mode::Log(every),
        })
    }

    fn in_mode(mode: Mode) -> Self {
        Self {
            mode,
            drawn: false,
            last: matches!(mode, Mode::Log(_)).then(Instant::now),
        }
    }

    /// Whether anything will be drawn.
    pub fn is_enabled(&self) -> bool {
        self.mode != Mode::Off
    }

    /// Redraws the line with `text` (at most every 100 ms), or writes it as a line of the log
    /// (at most as often as [`with_log_lines`](Self::with_log_lines) was told).
    pub fn update(&mut self, text: impl FnOnce() -> String) {
        let every = match self.mode {
            Mode::Off => return,
            Mode::Terminal => REDRAW,
            Mode::Log(every) => every,
        };
        if self.last.is_some_and(|t| t.elapsed() < every) {
            return;
        }
        self.last = Some(Instant::now());
        let mut err = std::io::stderr().lock();
        if matches!(self.mode, Mode::Log(_)) {
            let _ = writeln!(err, "{}", text());
        } else {
            let _ = write!(err, "\r{}\x1b[K", text());
            self.drawn = true;
        }
        let _ = err.flush();
    }

    /// Clears the line, so what follows starts on a clean one.
    pub fn finish(&mut self) {
        if self.drawn {
            let mut err = std::io::stderr().lock();
            let _ = write!(err, "\r\x1b[K");
            let _ = err.flush();
            self.drawn = false;
        }
    }
}

impl Drop for StatusLine {
    fn drop(&mut self) {
        self.finish();
    }
}

/// How long a certification runs before its status line shows.
const CERTIFY_QUIET: Duration = Duration::from_secs(1);

thread_local! {
    static CERTIFY_STATUS: std::cell::RefCell<Option<StatusLine>> =
        const { std::cell::RefCell::new(None) };
}

/// The status line of a certification that takes more than a second (a formula plant of many
/// dimensions on a large ball): the constant, the boxes so far, the bound and the best value
/// found; cleared when it is over (shown on a terminal only, as every status line). The hook [`etic_model::formula_plant::ProgressHook`].
pub fn certify_status(progress: Option<&etic_formula::certify::Progress>) {
    CERTIFY_STATUS.with(|status| {
        let mut status = status.borrow_mut();
        match progress {
            Some(p) if p.elapsed >= CERTIFY_QUIET => status
                .get_or_insert_with(|| StatusLine::new(false))
                .update(|| {
                    format!(
                        "certifying {}: {} boxes, its Jacobian bound in [{:.6}, {:.6}], {:.1} s",
                        p.quantity,
                        p.boxes,
                        p.jacobian_lower,
                        p.upper,
                        p.elapsed.as_secs_f64()
                    )
                }),
            Some(_) => {}
            None => {
                if let Some(mut line) = status.take() {
                    line.finish();
                }
            }
        }
    });
}

/// A text bar of `width` cells for `done` of `total`, e.g. `[#####.....]`.
pub fn bar(done: f64, total: f64, width: usize) -> String {
    let share = if total > 0.0 {
        (done / total).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let filled = (share * width as f64).round() as usize;
    format!("[{}{}]", "#".repeat(filled), ".".repeat(width - filled))
}

/// The live status of `etic run`: model time, events, the largest real delay so far and the slack
/// it leaves.
pub fn run_status(
    s: &crate::launch::LiveStatus,
    horizon: f64,
    tau: f64,
    tau_max: Option<f64>,
) -> String {
    let delay = match (s.max_delay, tau_max) {
        (Some(d), Some(m)) => format!("max delay {d:.5} (tau {tau}), slack left {:.5}", m - d),
        (Some(d), None) => format!("max delay {d:.5}"),
        (None, _) => "no impulse yet".to_string(),
    };
    format!(
        "{} t {:.2}/{horizon} model s, {} events, {} impulses, {delay}",
        bar(s.model_time, horizon, 20),
        s.model_time,
        s.events,
        s.impulses
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_bar_fills_with_the_share_done() {
        assert_eq!(bar(0.0, 10.0, 4), "[....]");
        assert_eq!(bar(5.0, 10.0, 4), "[##..]");
        assert_eq!(bar(12.0, 10.0, 4), "[####]");
        assert_eq!(bar(1.0, 0.0, 4), "[....]");
    }

    #[test]
    fn the_run_status_names_time_events_delay_and_slack() {
        let s = crate::launch::LiveStatus {
            model_time: 5.0,
            events: 7,
            impulses: 6,
            max_delay: Some(0.0502),
        };
        let text = run_status(&s, 10.0, 0.05, Some(0.0578));
        assert!(
            text.starts_with("[##########..........] t 5.00/10 model s"),
            "{text}"
        );
        assert!(text.contains("7 events, 6 impulses"), "{text}");
        assert!(text.contains("slack left 0.00760"), "{text}");
    }

    #[test]
    fn a_quiet_status_line_draws_nothing() {
        let mut line = StatusLine::new(true);
        assert!(!line.is_enabled());
        line.update(|| unreachable!("never rendered when quiet"));
    }
}
