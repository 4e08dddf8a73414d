//! The campaign's conservativeness figure (`etic campaign --plot`, `etic campaign merge --plot`):
//! per trigger (rows) and family (columns), the histogram of each checked row's empirical boundary
//! over its `tau_max`, on a log-2 axis in quarter octaves. Rows below 1 (not converging at a
//! delay the theorem admits) are drawn red, censored rows (converging up to the cap) as one grey
//! bar past it, `tau_max` is the line at 1, and the paper's example, measured the same way, a
//! dotted line in its trigger's panels.

use crate::campaign::boundary::{Boundary, CAP_FACTOR};
use crate::campaign::draw::Family;
use crate::campaign::report::CampaignReport;
use crate::figures::frame::{
    count_ticks, trim_number, xml_escape, Frame, LegendEntry, Page, Symbol, VerticalMark, MARK,
};
use etic_model::theory::TriggerKind;
use std::fmt::Write as _;

const DECIDED: &str = "#1f77b4";
const BELOW_ONE: &str = "#d62728";
const CENSORED: &str = "#9a9a9a";
const PAPER: &str = "#ff7f0e";
const THEOREM_DASH: &str = "5 3";
const PAPER_DASH: &str = "2 2";

/// Bins per octave of the ratio.
const BINS_PER_OCTAVE: f64 = 4.0;
/// The smallest `log2(ratio)` the axis shows; smaller ratios are counted in its first bin.
const AXIS_FLOOR: f64 = -3.0;

/// One panel's page: two fit side by side in a 740 px figure.
const PANEL: Page = Page {
    width: 360.0,
    height: 220.0,
    left: 52.0,
    right: 12.0,
    top: 24.0,
    font_size: 11.0,
    title_size: 11.0,
};
/// Height of the figure's title band [px].
const TITLE_BAND: f64 = 30.0;

/// One trigger and family: the ratios of its rows.
#[derive(Debug, Clone, PartialEq)]
pub struct Panel {
    /// The trigger.
    pub trigger: TriggerKind,
    /// The family.
    pub family: Family,
    /// `boundary / tau_max` of each row not censored.
    pub decided: Vec<f64>,
    /// Rows censored at the cap.
    pub censored: usize,
}

/// The figure: a grid of panels, triggers down, families across.
#[derive(Debug, Clone, PartialEq)]
pub struct BoundaryFigure {
    /// Title line.
    pub title: String,
    /// Families, in column order.
    pub families: Vec<Family>,
    /// Triggers, in row order.
    pub triggers: Vec<TriggerKind>,
    /// One per trigger and family, in row-major order.
    pub panels: Vec<Panel>,
    /// The paper's example's ratio per trigger.
    pub paper: Vec<(TriggerKind, f64)>,
}

impl BoundaryFigure {
    /// The figure of a campaign's report (its rows' boundaries).
    pub fn of(r: &CampaignReport) -> Self {
        let d = &r.definition;
        let mut panels = Vec::new();
        for &trigger in &d.triggers {
            for &family in &d.families {
                let bounds: Vec<&Boundary> = (r.rows.iter())
                    .filter(|row| row.trigger == trigger && row.family == family)
                    .filter_map(|row| row.boundary.as_ref())
                    .filter(|b| b.measured())
                    .collect();
                panels.push(Panel {
                    trigger,
                    family,
                    decided: (bounds.iter().filter(|b| !b.censored))
                        .map(|b| b.ratio)
                        .collect(),
                    censored: bounds.iter().filter(|b| b.censored).count(),
                });
            }
        }
        let planted = d
            .planted_bug_l1_factor
            .map_or(String::new(), |k| format!(", PLANTED BUG: L1 x {k}"));
        Self {
            title: format!(
                "empirical boundary / tau_max: seed {}, {} systems, horizon {} model s{planted}",
                d.seed, d.systems, d.horizon
            ),
            families: d.families.clone(),
            triggers: d.triggers.clone(),
            panels,
            paper: (r.paper_example.iter())
                .map(|p| (p.trigger, p.boundary.ratio))
                .collect(),
        }
    }

    /// The SVG document.
    pub fn to_svg(&self) -> String {
        let columns = self.families.len().max(1);
        let rows = self.triggers.len().max(1);
        let width = PANEL.width * columns as f64 + 20.0;
        let outer = self.outer_frame(width, rows);
        let mut svg = String::new();
        outer.open(&mut svg, &self.title);
        let x_range = self.x_range();
        for (i, panel) in self.panels.iter().enumerate() {
            let (row, column) = (i / columns, i % columns);
            let _ = writeln!(
                svg,
                r#"<g transform="translate({} {})">"#,
                10.0 + PANEL.width * column as f64,
                TITLE_BAND + PANEL.height * row as f64
            );
            self.panel(&mut svg, panel, x_range);
            svg.push_str("</g>\n");
        }
        outer.close(&mut svg);
        svg
    }

    /// The whole figure's frame: its title on top, the legend at the bottom, the panels between.
    fn outer_frame(&self, width: f64, rows: usize) -> Frame {
        let page = |height| Page {
            width,
            height,
            ..Page::COLUMN
        };
        let probe = Frame::on_page(page(1000.0), (0.0, 1.0), (0.0, 1.0), false, self.legend());
        let legend_band = 1000.0 - 40.0 - probe.x_axis();
        // The legend's first row sits 48 px under the outer frame's (undrawn) axis; the panels end
        // 30 px under it, above the legend.
        let height = TITLE_BAND + PANEL.height * rows as f64 + 10.0 + legend_band;
        Frame::on_page(page(height), (0.0, 1.0), (0.0, 1.0), false, self.legend())
    }

    /// `log2` of the ratios shown: from below the smallest (at least an octave under 1, at most
    /// [`AXIS_FLOOR`]) to past the cap, where the censored bar goes.
    fn x_range(&self) -> (f64, f64) {
        let smallest = (self.panels.iter().flat_map(|p| p.decided.iter()))
            .chain(self.paper.iter().map(|(_, r)| r))
            .map(|r| r.log2())
            .filter(|v| v.is_finite())
            .fold(-1.0f64, f64::min);
        let lo = (smallest * BINS_PER_OCTAVE).floor() / BINS_PER_OCTAVE;
        (
            lo.max(AXIS_FLOOR),
            CAP_FACTOR.log2() + 2.0 / BINS_PER_OCTAVE,
        )
    }

    fn panel(&self, svg: &mut String, panel: &Panel, (lo, hi): (f64, f64)) {
        let bins = self.bins(panel, lo);
        let top = bins
            .iter()
            .map(|b| b.1)
            .max()
            .unwrap_or(0)
            .max(panel.censored)
            .max(1) as f64;
        let frame = Frame::on_page(PANEL, (lo, hi), (0.0, top * 1.1), false, Vec::new());
        let x_ticks: Vec<(f64, String)> = ((lo.ceil() as i32)..=(CAP_FACTOR.log2() as i32))
            .map(|k| (f64::from(k), format!("{}x", trim_number(2f64.powi(k)))))
            .collect();
        frame.grid(svg, &x_ticks, &count_ticks(top * 1.1));
        let width = 1.0 / BINS_PER_OCTAVE;
        for &(left, count) in &bins {
            let colour = if left < 0.0 { BELOW_ONE } else { DECIDED };
            bar(svg, &frame, (left, left + width), count, colour, "bar");
        }
        if panel.censored > 0 {
            let at = CAP_FACTOR.log2() + 0.5 * width;
            bar(
                svg,
                &frame,
                (at, at + width),
                panel.censored,
                CENSORED,
                "censored",
            );
        }
        frame.vertical_mark(
            svg,
            &VerticalMark {
                at: 0.0,
                colour: MARK,
                dash: THEOREM_DASH,
                label: "tau_max",
                row: 0,
            },
        );
        if let Some((_, ratio)) = self.paper.iter().find(|(t, _)| *t == panel.trigger) {
            let label = format!("paper {ratio:.1}x");
            frame.vertical_mark(
                svg,
                &VerticalMark {
                    at: ratio.log2(),
                    colour: PAPER,
                    dash: PAPER_DASH,
                    label: &label,
                    row: 1,
                },
            );
        }
        frame.axes(svg, "boundary / tau_max", "rows");
        let rows = panel.decided.len() + panel.censored;
        let median = median(&panel.decided, panel.censored)
            .map_or(String::new(), |m| format!(", median {m:.2}x"));
        let _ = writeln!(
            svg,
            r#"<text x="{}" y="15" text-anchor="middle" font-size="{}">{}</text>"#,
            PANEL.width / 2.0,
            PANEL.title_size,
            xml_escape(&format!(
                "{} {}: {rows} row{}{median}, {} censored",
                panel.trigger.as_str(),
                panel.family.as_str(),
                if rows == 1 { "" } else { "s" },
                panel.censored
            ))
        );
    }

    /// Non-empty bins of a panel's decided ratios: `(left edge in log2, count)`.
    fn bins(&self, panel: &Panel, lo: f64) -> Vec<(f64, usize)> {
        let mut counts = std::collections::BTreeMap::<i64, usize>::new();
        for r in &panel.decided {
            let x = r.log2().max(lo);
            *counts
                .entry((x * BINS_PER_OCTAVE).floor() as i64)
                .or_default() += 1;
        }
        (counts.into_iter())
            .map(|(k, n)| (k as f64 / BINS_PER_OCTAVE, n))
            .collect()
    }

    fn legend(&self) -> Vec<LegendEntry> {
        let mut legend = vec![
            LegendEntry::new(Symbol::Bar { colour: DECIDED }, "rows"),
            LegendEntry::new(Symbol::Bar { colour: BELOW_ONE }, "below tau_max"),
            LegendEntry::new(
                Symbol::Bar { colour: CENSORED },
                format!("censored: converging up to {CAP_FACTOR}x"),
            ),
            LegendEntry::new(
                Symbol::Line {
                    colour: MARK,
                    dash: Some(THEOREM_DASH),
                },
                "tau_max (Theorem)",
            ),
        ];
        if !self.paper.is_empty() {
            legend.push(LegendEntry::new(
                Symbol::Line {
                    colour: PAPER,
                    dash: Some(PAPER_DASH),
                },
                "the paper's example",
            ));
        }
        legend
    }
}

/// A bar over `[x0, x1]` (data x) of height `count`, with a class a reader (or a test) can find.
fn bar(
    svg: &mut String,
    frame: &Frame,
    (x0, x1): (f64, f64),
    count: usize,
    colour: &str,
    class: &str,
) {
    let (left, right) = (frame.x(x0), frame.x(x1));
    let (top, bottom) = (frame.y(count as f64), frame.y(0.0));
    let _ = writeln!(
        svg,
        r#"<rect class="{class}" x="{:.2}" y="{top:.2}" width="{:.2}" height="{:.2}" fill="{colour}" stroke="white" stroke-width="0.5"><title>{count}</title></rect>"#,
        left,
        (right - left).max(0.5),
        (bottom - top).max(0.0)
    );
}

/// The median of the decided ratios with `censored` more above every one of them (`None` when
/// the median is itself censored, or there are no rows).
fn median(decided: &[f64], censored: usize) -> Option<f64> {
    let mut sorted = decided.to_vec();
    sorted.sort_by(f64::total_cmp);
    let n = sorted.len() + censored;
    sorted.get(n.checked_sub(1)? / 2).copied()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn figure() -> BoundaryFigure {
        BoundaryFigure {
            title: "t".into(),
            families: vec![Family::Linear, Family::Formula],
            triggers: vec![TriggerKind::Etm1],
            panels: vec![
                Panel {
                    trigger: TriggerKind::Etm1,
                    family: Family::Linear,
                    decided: vec![1.5, 1.6, 2.1, 0.8],
                    censored: 2,
                },
                Panel {
                    trigger: TriggerKind::Etm1,
                    family: Family::Formula,
                    decided: vec![3.0],
                    censored: 0,
                },
            ],
            paper: vec![(TriggerKind::Etm1, 2.0)],
        }
    }

    #[test]
    fn each_bin_is_a_bar_censored_rows_are_apart_and_both_lines_are_drawn() {
        let svg = figure().to_svg();
        // 1.5 and 1.6 share a quarter octave; 2.1, 0.8 and 3.0 are alone.
        assert_eq!(svg.matches(r#"class="bar""#).count(), 4, "{svg}");
        assert_eq!(svg.matches(r#"class="censored""#).count(), 1);
        assert!(svg.contains("<title>2</title>"));
        assert!(svg.contains(BELOW_ONE), "the row below 1 is red");
        assert!(svg.contains(">tau_max<") && svg.contains(">paper 2.0x<"));
        assert!(svg.contains("etm1 linear: 6 rows, median 1.60x, 2 censored"));
        assert!(svg.contains(">64x<") && svg.contains(">1x<"));
        let parsed = resvg::usvg::Tree::from_str(&svg, &resvg::usvg::Options::default());
        assert!(parsed.is_ok(), "{svg}");
    }

    #[test]
    fn the_median_counts_censored_rows_above_every_decided_one() {
        assert_eq!(median(&[1.0, 2.0, 3.0], 0), Some(2.0));
        assert_eq!(median(&[3.0, 1.0], 1), Some(3.0));
        assert_eq!(median(&[1.0], 2), None);
        assert_eq!(median(&[], 0), None);
    }
}
