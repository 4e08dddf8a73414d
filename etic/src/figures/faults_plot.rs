//! The fault campaign's figure (`etic bench faults --plot-dir`): the final `V` of each injected
//! impulse delay, stable or not, against the theorem's `tau_max` and the empirical boundary.

use crate::figures::frame::{
    decades, linear_ticks, log_ticks, Frame, LegendEntry, Symbol, VerticalMark,
};
use std::fmt::Write as _;

const STABLE: &str = "#2ca02c";
const UNSTABLE: &str = "#d62728";
const THEOREM: &str = "#d62728";
const EMPIRICAL: &str = "#555555";

/// One row of the campaign: the total delay of every impulse and where the loop ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CampaignPoint {
    /// `tau` plus the injected extra delay [model s].
    pub total_delay: f64,
    /// `V` at the end of the run (the worst seed).
    pub final_norm: f64,
    /// The loop stayed stable.
    pub stable: bool,
}

/// Final `V` against the total impulse delay.
#[derive(Debug, Clone, PartialEq)]
pub struct FaultCampaignFigure<'a> {
    /// Title line.
    pub title: &'a str,
    /// The rows without drops.
    pub points: &'a [CampaignPoint],
    /// The nominal delay.
    pub tau: f64,
    /// The theorem's admissible delay.
    pub tau_max: Option<f64>,
    /// The smallest total delay found to destabilise the loop.
    pub boundary: Option<f64>,
}

impl FaultCampaignFigure<'_> {
    /// The SVG document.
    pub fn to_svg(&self) -> String {
        let finite: Vec<&CampaignPoint> = self
            .points
            .iter()
            .filter(|p| p.total_delay.is_finite() && p.final_norm.is_finite() && p.final_norm > 0.0)
            .collect();
        let (y_lo, y_hi) = norm_decades(&finite);
        let frame = Frame::new(self.delay_range(&finite), (y_lo, y_hi), true, self.legend());
        let mut svg = String::new();
        frame.open(&mut svg, self.title);
        frame.grid(
            &mut svg,
            &linear_ticks(frame.x_range.0, frame.x_range.1, 6.0),
            &log_ticks(y_lo, y_hi),
        );
        for (value, colour, dash, label) in [
            (self.tau_max, THEOREM, "5,3", "tau_max"),
            (self.boundary, EMPIRICAL, "2,2", "boundary"),
        ] {
            if let Some(at) = value {
                let mark = VerticalMark {
                    at,
                    colour,
                    dash,
                    label,
                    row: 0,
                };
                frame.vertical_mark(&mut svg, &mark);
            }
        }
        for p in &finite {
            let colour = if p.stable { STABLE } else { UNSTABLE };
            let _ = writeln!(
                svg,
                r#"<circle cx="{:.2}" cy="{:.2}" r="3.6" fill="{colour}"/>"#,
                frame.x(p.total_delay),
                frame.y(p.final_norm)
            );
        }
        frame.axes(
            &mut svg,
            "total impulse delay tau + injected [model s]",
            "final V",
        );
        frame.close(&mut svg);
        svg
    }

    /// The x axis: the rows' delays, tau and both bounds, with a margin.
    fn delay_range(&self, finite: &[&CampaignPoint]) -> (f64, f64) {
        let xs = finite.iter().map(|p| p.total_delay).chain(
            [Some(self.tau), self.tau_max, self.boundary]
                .into_iter()
                .flatten(),
        );
        let (lo, hi) = xs.fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| {
            (l.min(v), h.max(v))
        });
        let (lo, hi) = if lo.is_finite() { (lo, hi) } else { (0.0, 1.0) };
        let pad = (hi - lo).max(1e-9) * 0.04;
        (lo - pad, hi + pad)
    }

    /// The two colours, then each bound that is known.
    fn legend(&self) -> Vec<LegendEntry> {
        let mut legend = vec![
            LegendEntry::new(Symbol::Bar { colour: STABLE }, "stable"),
            LegendEntry::new(Symbol::Bar { colour: UNSTABLE }, "not stable"),
        ];
        if let Some(m) = self.tau_max {
            legend.push(LegendEntry::new(
                Symbol::Line {
                    colour: THEOREM,
                    dash: Some("5,3"),
                },
                format!("tau_max (Theorem) = {m:.4}"),
            ));
        }
        if let Some(b) = self.boundary {
            legend.push(LegendEntry::new(
                Symbol::Line {
                    colour: EMPIRICAL,
                    dash: Some("2,2"),
                },
                format!("empirical boundary = {b:.4}"),
            ));
        }
        legend
    }
}

/// Whole decades covering the rows' final `V` (1e-3 to 1 if there is none).
fn norm_decades(finite: &[&CampaignPoint]) -> (f64, f64) {
    let (lo, hi) = finite
        .iter()
        .map(|p| p.final_norm)
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| {
            (l.min(v), h.max(v))
        });
    if lo.is_finite() {
        decades(lo, hi)
    } else {
        (1e-3, 1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_figure_marks_both_bounds_and_colours_each_row() {
        let points = [
            CampaignPoint {
                total_delay: 0.05,
                final_norm: 0.07,
                stable: true,
            },
            CampaignPoint {
                total_delay: 0.12,
                final_norm: 4e5,
                stable: false,
            },
        ];
        let svg = FaultCampaignFigure {
            title: "campaign",
            points: &points,
            tau: 0.05,
            tau_max: Some(0.0578),
            boundary: Some(0.1156),
        }
        .to_svg();
        assert!(svg.contains("tau_max (Theorem) = 0.0578"));
        assert!(svg.contains("empirical boundary = 0.1156"));
        assert!(svg.contains("final V") && svg.contains("[model s]"));
        assert_eq!(
            svg.matches(STABLE).count(),
            2,
            "one dot and one legend entry"
        );
        assert!(svg.contains(UNSTABLE));
    }
}
