//! The stability map of `etic sweep --plot` as SVG: impulses against the swept parameter, one
//! marker per point, green where the loop stayed stable and red where it did not, hollow where the
//! theorem's conditions fail, and the theorem's `tau_max` as a dashed line.

use crate::figures::frame::{
    count_ticks, linear_ticks, trim_number, Frame, LegendEntry, Symbol, VerticalMark,
};
use crate::sweep::{SweepPoint, SweepReport};
use std::fmt::Write as _;

const STABLE: &str = "#2ca02c";
const UNSTABLE: &str = "#d62728";
const BOUND: &str = "#555555";
const BOUND_DASH: &str = "5 3";
const MARKER_RADIUS: f64 = 4.0;

/// What the figure shows.
pub struct SweepFigure<'a> {
    /// Title line.
    pub title: &'a str,
    /// The x axis label, with the unit.
    pub axis_label: &'a str,
    /// The sweep.
    pub report: &'a SweepReport,
}

impl SweepFigure<'_> {
    /// The SVG document.
    pub fn to_svg(&self) -> String {
        let frame = self.frame();
        let (x_lo, x_hi) = frame.x_range;
        let mut svg = String::new();
        frame.open(&mut svg, self.title);
        frame.grid(
            &mut svg,
            &linear_ticks(x_lo, x_hi, 6.0),
            &count_ticks(frame.y_range.1),
        );
        // The theorem's bound, where the axis has one and it falls on the axis.
        if let Some(m) = self.bound_on_axis(&frame) {
            frame.vertical_mark(
                &mut svg,
                &VerticalMark {
                    at: m,
                    colour: BOUND,
                    dash: BOUND_DASH,
                    label: "tau_max (Theorem)",
                    row: 0,
                },
            );
        }
        for p in &self.report.points {
            let (x, y) = (frame.x(p.value), frame.y(p.impulses as f64));
            let _ = writeln!(svg, "{}", marker(x, y, p));
        }
        frame.axes(&mut svg, self.axis_label, "impulses over the horizon");
        frame.close(&mut svg);
        svg
    }

    /// The swept range with a margin either side, so the end markers are not cut by the axes,
    /// and the impulses from 0 to a little over the most.
    fn frame(&self) -> Frame {
        let points = &self.report.points;
        let (lo, hi) = points
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), p| {
                (l.min(p.value), h.max(p.value))
            });
        let (lo, hi) = if lo < hi {
            (lo, hi)
        } else {
            (lo - 0.5, lo + 0.5)
        };
        let pad = (hi - lo) * 0.04;
        let y_top = points.iter().map(|p| p.impulses).max().unwrap_or(0).max(1) as f64 * 1.12;
        Frame::new(
            (lo - pad, hi + pad),
            (0.0, y_top),
            false,
            self.legend(lo - pad, hi + pad),
        )
    }

    /// The theorem's bound when it lies inside the frame's x range.
    fn bound_on_axis(&self, frame: &Frame) -> Option<f64> {
        let (lo, hi) = frame.x_range;
        let bound = self.report.theorem_bound.as_ref()?.value?;
        (lo..=hi).contains(&bound).then_some(bound)
    }

    /// The markers' meanings, then the bound (whether it is drawn, off the axis or missing).
    fn legend(&self, x_lo: f64, x_hi: f64) -> Vec<LegendEntry> {
        let circle = |fill, stroke| Symbol::Circle {
            radius: MARKER_RADIUS,
            fill,
            stroke: Some(stroke),
        };
        let mut legend = vec![
            LegendEntry::new(circle(STABLE, STABLE), "stable"),
            LegendEntry::new(circle(UNSTABLE, UNSTABLE), "not stable"),
            LegendEntry::new(
                circle("white", "#333333"),
                "hollow: the theorem's conditions fail",
            ),
        ];
        if let Some(bound) = &self.report.theorem_bound {
            let name = bound.name;
            let text = match bound.value {
                Some(m) if (x_lo..=x_hi).contains(&m) => {
                    format!("{name} (Theorem) = {}", trim_number(m))
                }
                Some(m) => format!("{name} (Theorem) = {}, off the axis", trim_number(m)),
                None => format!("{name} (Theorem): no delay is admissible"),
            };
            let symbol = Symbol::Line {
                colour: BOUND,
                dash: Some(BOUND_DASH),
            };
            legend.push(LegendEntry::new(symbol, text));
        }
        legend
    }
}

/// A point's marker: its colour says whether the loop stayed stable, a hollow one that the
/// theorem's conditions fail there.
fn marker(x: f64, y: f64, p: &SweepPoint) -> String {
    let colour = if p.stable { STABLE } else { UNSTABLE };
    let fill = if p.admissible { colour } else { "white" };
    format!(
        r#"<circle cx="{x:.2}" cy="{y:.2}" r="{MARKER_RADIUS}" fill="{fill}" stroke="{colour}" stroke-width="1.6"><title>{} impulses{}{}</title></circle>"#,
        p.impulses,
        if p.stable { ", stable" } else { ", not stable" },
        if p.admissible {
            ""
        } else {
            ", theorem's conditions fail"
        }
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::closed_loop::simulate::StopReason;
    use crate::sweep::{AxisBound, SweepParam};

    fn point(value: f64, impulses: u64, stable: bool, admissible: bool) -> SweepPoint {
        SweepPoint {
            value,
            impulses,
            min_inter_event: Some(0.3),
            inter_event_bound: 0.06,
            gap_ratio: Some(5.0),
            zeno_free: true,
            stable,
            admissible,
            tau_max: Some(0.0578),
            guarantee_held: stable && admissible,
            final_norm: 0.01,
            final_time: 5.0,
            stop: StopReason::Horizon,
        }
    }

    fn report(param: SweepParam, tau_max: Option<f64>) -> SweepReport {
        SweepReport {
            trigger: "etm1",
            param,
            unit: param.unit(),
            from: 0.01,
            to: 0.3,
            steps: 3,
            base: crate::report::Params::of(
                &etic_spec::scenario::ScenarioArgs {
                    horizon: Some(5.0),
                    ..Default::default()
                }
                .validate()
                .unwrap(),
            ),
            theorem_bound: (param == SweepParam::Tau).then_some(AxisBound {
                name: "tau_max",
                theorem: "Theorem 1",
                value: tau_max,
            }),
            empirical_boundary: Some(0.3),
            points: vec![
                point(0.01, 8, true, true),
                point(0.155, 12, true, false),
                point(0.3, 11, false, false),
            ],
        }
    }

    #[test]
    fn the_map_marks_stability_admissibility_and_tau_max() {
        let r = report(SweepParam::Tau, Some(0.0578));
        let svg = SweepFigure {
            title: "etm1 <sweep>",
            axis_label: "tau [model s]",
            report: &r,
        }
        .to_svg();
        assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
        assert!(svg.contains(r#"width="500" height="320""#));
        assert!(svg.contains("etm1 &lt;sweep&gt;"));
        assert!(svg.contains("tau [model s]") && svg.contains("impulses over the horizon"));
        assert!(svg.contains("tau_max (Theorem) = 0.0578"));
        // Three points and three legend markers.
        assert_eq!(svg.matches("<circle").count(), 6);
        assert_eq!(
            svg.matches(&format!(r#"fill="{STABLE}" stroke="{STABLE}""#))
                .count(),
            2
        );
        assert_eq!(
            svg.matches(&format!(r#"fill="white" stroke="{UNSTABLE}""#))
                .count(),
            1
        );
        // The bound's line on the plot and in the legend.
        assert_eq!(svg.matches("stroke-dasharray").count(), 2);
    }

    #[test]
    fn a_bound_off_the_axis_is_named_not_drawn_and_other_axes_have_none() {
        let mut r = report(SweepParam::Tau, Some(0.0578));
        r.points.remove(0);
        let svg = SweepFigure {
            title: "t",
            axis_label: "tau [model s]",
            report: &r,
        }
        .to_svg();
        assert!(svg.contains("off the axis"));
        assert_eq!(svg.matches("stroke-dasharray").count(), 1);

        let r = report(SweepParam::B, None);
        let svg = SweepFigure {
            title: "t",
            axis_label: "b [1/model s]",
            report: &r,
        }
        .to_svg();
        assert!(!svg.contains("tau_max") && !svg.contains("stroke-dasharray"));
    }

    #[test]
    fn more_impulses_sit_higher_on_whole_number_ticks_with_the_legend_under_the_axis() {
        let r = report(SweepParam::Tau, Some(0.0578));
        let svg = SweepFigure {
            title: "t",
            axis_label: "tau [model s]",
            report: &r,
        }
        .to_svg();
        // The points' centres, in the order of the report: 8, 12 and 11 impulses.
        let cy: Vec<f64> = svg
            .split("<circle ")
            .skip(1)
            .take(6)
            .filter(|c| c.contains("<title>"))
            .map(|c| {
                let start = c.find("cy=\"").unwrap() + 4;
                c[start..].split('"').next().unwrap().parse().unwrap()
            })
            .collect();
        assert_eq!(cy.len(), 3);
        assert!(cy[1] < cy[2] && cy[2] < cy[0], "{cy:?}");
        // Counts have whole-number ticks only.
        assert!(svg.contains(">10<") && !svg.contains(">2.5<"));
        // The legend's rows are under the axis label.
        let label_at = svg.find(">tau [model s]<").unwrap();
        for entry in [">stable<", ">not stable<", "tau_max (Theorem) = 0.0578"] {
            assert!(svg.find(entry).unwrap() > label_at, "{entry}");
        }
    }
}
