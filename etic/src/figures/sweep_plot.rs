//! The stability map of `etic sweep --plot` as SVG: impulses against the swept parameter, one
//! marker per point, green where the loop stayed stable and red where it did not, hollow where the
//! theorem's conditions fail, and the theorem's `tau_max` as a dashed line.

use crate::figures::frame::{tick_step, ticks, trim_number, xml_escape};
use crate::sweep::{SweepPoint, SweepReport};
use std::fmt::Write as _;

// Sized for a paper column: about 3.5 in wide at 144 dpi.
const WIDTH: f64 = 500.0;
const HEIGHT: f64 = 320.0;
const LEFT: f64 = 56.0;
const RIGHT: f64 = 14.0;
const TOP: f64 = 30.0;
const BOTTOM: f64 = 76.0;
const STABLE: &str = "#2ca02c";
const UNSTABLE: &str = "#d62728";
const BOUND: &str = "#555555";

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
        // A margin either side, so the end markers are not cut by the axes.
        let pad = (hi - lo) * 0.04;
        let (x_lo, x_hi) = (lo - pad, hi + pad);
        let y_top = points.iter().map(|p| p.impulses).max().unwrap_or(0).max(1) as f64 * 1.12;
        let plot_w = WIDTH - LEFT - RIGHT;
        let plot_h = HEIGHT - TOP - BOTTOM;
        let x_axis = TOP + plot_h;
        let sx = |v: f64| LEFT + (v - x_lo) / (x_hi - x_lo) * plot_w;
        let sy = |n: f64| x_axis - (n / y_top).clamp(0.0, 1.0) * plot_h;

        let mut svg = String::new();
        let _ = writeln!(
            svg,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{WIDTH}" height="{HEIGHT}" viewBox="0 0 {WIDTH} {HEIGHT}" font-family="Helvetica, Arial, sans-serif" font-size="11">"#
        );
        let _ = writeln!(
            svg,
            r#"<rect width="{WIDTH}" height="{HEIGHT}" fill="white"/>"#
        );
        let _ = writeln!(
            svg,
            r#"<text x="{}" y="18" text-anchor="middle" font-size="12">{}</text>"#,
            WIDTH / 2.0,
            xml_escape(self.title)
        );

        // Grid and ticks first, so markers draw over them.
        for v in ticks(x_lo, x_hi, 6.0) {
            let x = sx(v);
            let _ = writeln!(
                svg,
                r##"<line x1="{x:.2}" y1="{TOP}" x2="{x:.2}" y2="{x_axis}" stroke="#e4e4e4"/><text x="{x:.2}" y="{:.2}" text-anchor="middle">{}</text>"##,
                x_axis + 14.0,
                trim_number(v)
            );
        }
        let y_step = tick_step(y_top, 5.0).max(1.0);
        let mut n = 0.0;
        while n <= y_top {
            let y = sy(n);
            let _ = writeln!(
                svg,
                r##"<line x1="{LEFT}" y1="{y:.2}" x2="{:.2}" y2="{y:.2}" stroke="#e4e4e4"/><text x="{:.2}" y="{:.2}" text-anchor="end">{}</text>"##,
                LEFT + plot_w,
                LEFT - 5.0,
                y + 4.0,
                trim_number(n)
            );
            n += y_step;
        }
        let _ = writeln!(
            svg,
            r#"<g stroke="black" stroke-width="1"><line x1="{LEFT}" y1="{x_axis}" x2="{:.2}" y2="{x_axis}"/><line x1="{LEFT}" y1="{TOP}" x2="{LEFT}" y2="{x_axis}"/></g>"#,
            LEFT + plot_w
        );
        let _ = writeln!(
            svg,
            r#"<text x="{:.2}" y="{:.2}" text-anchor="middle" font-size="12">{}</text>"#,
            LEFT + plot_w / 2.0,
            x_axis + 32.0,
            xml_escape(self.axis_label)
        );
        let _ = writeln!(
            svg,
            r#"<text transform="translate(16 {:.2}) rotate(-90)" text-anchor="middle" font-size="12">impulses over the horizon</text>"#,
            TOP + plot_h / 2.0
        );

        // The theorem's bound, where the axis has one and it falls on the axis.
        let tau_max = self
            .report
            .theorem_bound
            .as_ref()
            .map(|b| (b.name, b.value));
        if let Some((_, Some(m))) = tau_max {
            if (x_lo..=x_hi).contains(&m) {
                let x = sx(m);
                let (anchor, dx) = if x > LEFT + plot_w * 0.7 {
                    ("end", -4.0)
                } else {
                    ("start", 4.0)
                };
                let _ = writeln!(
                    svg,
                    r##"<line x1="{x:.2}" y1="{TOP}" x2="{x:.2}" y2="{x_axis}" stroke="{BOUND}" stroke-width="1.4" stroke-dasharray="5 3"/><text x="{:.2}" y="{:.2}" text-anchor="{anchor}" fill="{BOUND}">tau_max (Theorem)</text>"##,
                    x + dx,
                    TOP + 11.0,
                );
            }
        }

        for p in points {
            let _ = writeln!(svg, "{}", marker(sx(p.value), sy(p.impulses as f64), p));
        }

        // Legend: under the axis label, so it never covers a marker; the bound on a row of its own.
        let bound_row = tau_max.is_some();
        let ly = if bound_row {
            HEIGHT - 26.0
        } else {
            HEIGHT - 14.0
        };
        let x0 = LEFT - 20.0;
        let dot = |x: f64, fill: &str, stroke: &str| {
            format!(
                r#"<circle cx="{x:.2}" cy="{ly:.2}" r="4" fill="{fill}" stroke="{stroke}" stroke-width="1.6"/>"#
            )
        };
        let entries = [
            (dot(x0, STABLE, STABLE), "stable", 0.0),
            (dot(x0 + 62.0, UNSTABLE, UNSTABLE), "not stable", 62.0),
            (
                dot(x0 + 142.0, "white", "#333333"),
                "hollow: the theorem's conditions fail",
                142.0,
            ),
        ];
        for (symbol, text, dx) in entries {
            let _ = writeln!(
                svg,
                r#"{symbol}<text x="{:.2}" y="{:.2}">{text}</text>"#,
                x0 + dx + 9.0,
                ly + 4.0
            );
        }
        if let Some((name, value)) = tau_max {
            let ly = HEIGHT - 10.0;
            let text = match value {
                Some(m) if (x_lo..=x_hi).contains(&m) => {
                    format!("{name} (Theorem) = {}", trim_number(m))
                }
                Some(m) => format!("{name} (Theorem) = {}, off the axis", trim_number(m)),
                None => format!("{name} (Theorem): no delay is admissible"),
            };
            let _ = writeln!(
                svg,
                r#"<line x1="{x0:.2}" y1="{:.2}" x2="{x0:.2}" y2="{:.2}" stroke="{BOUND}" stroke-width="1.4" stroke-dasharray="5 3"/><text x="{:.2}" y="{:.2}">{text}</text>"#,
                ly - 6.0,
                ly + 5.0,
                x0 + 9.0,
                ly + 4.0
            );
        }
        svg.push_str("</svg>\n");
        svg
    }
}

/// A point's marker: its colour says whether the loop stayed stable, a hollow one that the
/// theorem's conditions fail there.
fn marker(x: f64, y: f64, p: &SweepPoint) -> String {
    let colour = if p.stable { STABLE } else { UNSTABLE };
    let fill = if p.admissible { colour } else { "white" };
    format!(
        r#"<circle cx="{x:.2}" cy="{y:.2}" r="4" fill="{fill}" stroke="{colour}" stroke-width="1.6"><title>{} impulses{}{}</title></circle>"#,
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
    use crate::simulate::StopReason;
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
                &etic_common::scenario::ScenarioArgs {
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
}
