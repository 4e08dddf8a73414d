//! The replay's figure: `||x(t)||` of the real run (the plant's samples) and of the replay
//! overlaid, and their difference, on one logarithmic axis against model time.

use crate::figures::frame::{
    decades, linear_ticks, log_ticks, Frame, LegendEntry, Symbol, PALETTE,
};
use crate::replay::ReplayReport;

/// The most points a curve is drawn through (a long run has hundreds of thousands of samples).
const MAX_POINTS: usize = 2000;

/// What the figure shows.
pub struct ReplayFigure<'a> {
    report: &'a ReplayReport,
}

impl<'a> ReplayFigure<'a> {
    /// The figure of `report`.
    pub fn of(report: &'a ReplayReport) -> Self {
        Self { report }
    }

    /// The SVG document.
    pub fn to_svg(&self) -> String {
        let norms = &self.report.outcome.norms;
        let stride = norms.len().div_ceil(MAX_POINTS).max(1);
        // Every stride-th point, and for the difference the largest of each stride, so a spike
        // between drawn points still shows.
        let drawn: Vec<[f64; 4]> = norms
            .chunks(stride)
            .map(|c| {
                let worst = c.iter().map(|p| (p[1] - p[2]).abs()).fold(0.0, f64::max);
                [c[0][0], c[0][1], c[0][2], worst]
            })
            .collect();
        let positive = drawn
            .iter()
            .flat_map(|p| [p[1], p[2], p[3]])
            .filter(|v| v.is_finite() && *v > 0.0);
        let (lo, hi) = positive.fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| {
            (l.min(v), h.max(v))
        });
        let (lo, hi) = if lo < hi {
            decades(lo, hi)
        } else {
            (1e-12, 1.0)
        };
        let t_end = drawn.last().map_or(1.0, |p| p[0]).max(1e-9);
        let o = &self.report.outcome;
        let legend = vec![
            LegendEntry::new(
                Symbol::Line {
                    colour: PALETTE[0],
                    dash: None,
                },
                "V real (plant's samples)",
            ),
            LegendEntry::new(
                Symbol::Line {
                    colour: PALETTE[1],
                    dash: Some("5 3"),
                },
                "V replayed",
            ),
            LegendEntry::new(
                Symbol::Line {
                    colour: PALETTE[2],
                    dash: None,
                },
                format!("|difference| (max {:.2e})", o.max_norm_difference),
            ),
        ];
        let frame = Frame::new((0.0, t_end), (lo, hi), true, legend);
        let mut svg = String::new();
        let verdict = if o.agree { "agree" } else { "disagree" };
        frame.open(
            &mut svg,
            &format!("real against replay: {} events, {verdict}", o.events[0]),
        );
        frame.grid(&mut svg, &linear_ticks(0.0, t_end, 8.0), &log_ticks(lo, hi));
        for (column, colour, dash) in [
            (1, PALETTE[0], None),
            (2, PALETTE[1], Some("5 3")),
            (3, PALETTE[2], None),
        ] {
            let points: Vec<(f64, f64)> = drawn
                .iter()
                .filter(|p| p[column].is_finite() && p[column] > 0.0)
                .map(|p| (frame.x(p[0]), frame.y(p[column])))
                .collect();
            frame.polyline(&mut svg, &points, colour, 1.2, dash);
        }
        frame.axes(&mut svg, "model time t [s]", "||x(t)|| and the difference");
        frame.close(&mut svg);
        svg
    }
}
