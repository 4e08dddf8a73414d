//! The paper's figure as SVG: `||x(t)||` against the threshold line `a e^{-bt}`, impulses as
//! vertical segments, event times marked.

use crate::closed_loop::simulate::{EventRecord, TrajectoryPoint};
use crate::figures::frame::{linear_ticks, Frame, LegendEntry, Page, Symbol};
use etic_model::theory::ThresholdLine;
use std::fmt::Write as _;

const NORM: &str = "#1f77b4";
const THRESHOLD: &str = "#d62728";
const THRESHOLD_DASH: &str = "6 4";
const IMPULSE: &str = "#2ca02c";
const EVENT: &str = "#ff7f0e";
/// Segments of the threshold curve across the time axis.
const THRESHOLD_SEGMENTS: usize = 400;

/// What the figure shows.
pub struct TrajectoryFigure<'a> {
    /// Title line.
    pub title: &'a str,
    /// Points in time order; two at each impulse time (before and after).
    pub trajectory: &'a [TrajectoryPoint],
    /// Events (their times are marked, their impulses drawn).
    pub events: &'a [EventRecord],
    /// The threshold line.
    pub line: ThresholdLine,
    /// Right end of the time axis.
    pub horizon: f64,
}

impl TrajectoryFigure<'_> {
    /// The SVG document.
    pub fn to_svg(&self) -> String {
        let frame = self.frame();
        let (v_lo, v_hi) = frame.y_range;
        let mut svg = String::new();
        frame.open(&mut svg, self.title);
        frame.grid(
            &mut svg,
            &linear_ticks(0.0, self.horizon, 8.0),
            &linear_ticks(v_lo, v_hi, 6.0),
        );
        self.draw_threshold(&frame, &mut svg);
        let norm: Vec<(f64, f64)> = self
            .trajectory
            .iter()
            .map(|p| (frame.x(p.t), frame.y(p.v)))
            .collect();
        frame.polyline(&mut svg, &norm, NORM, 1.3, None);
        self.draw_impulses(&frame, &mut svg);
        self.draw_events(&frame, &mut svg);
        frame.axes(&mut svg, "model time t [s]", "V(x(t)) = ||x(t)||");
        frame.close(&mut svg);
        svg
    }

    /// The paper's page, from 0 to a little over the largest of `V` and `a`.
    fn frame(&self) -> Frame {
        let v_max = self
            .trajectory
            .iter()
            .map(|p| p.v)
            .filter(|v| v.is_finite())
            .fold(self.line.a, f64::max)
            * 1.08;
        let legend = vec![
            LegendEntry::new(
                Symbol::Line {
                    colour: NORM,
                    dash: None,
                },
                "||x(t)||",
            ),
            LegendEntry::new(
                Symbol::Line {
                    colour: THRESHOLD,
                    dash: Some(THRESHOLD_DASH),
                },
                "threshold a e^(-bt)",
            ),
            LegendEntry::new(Symbol::Upright { colour: IMPULSE }, "impulse at t_k + tau"),
            LegendEntry::new(
                Symbol::Circle {
                    radius: 3.0,
                    fill: EVENT,
                    stroke: None,
                },
                "event t_k",
            ),
        ];
        Frame::on_page(
            Page::PAPER,
            (0.0, self.horizon),
            (0.0, v_max),
            false,
            legend,
        )
    }

    /// The threshold line `a e^{-bt}`, sampled finely enough to look smooth.
    fn draw_threshold(&self, frame: &Frame, svg: &mut String) {
        let points: Vec<(f64, f64)> = (0..=THRESHOLD_SEGMENTS)
            .map(|i| {
                let t = self.horizon * i as f64 / THRESHOLD_SEGMENTS as f64;
                (frame.x(t), frame.y(self.line.at(t)))
            })
            .collect();
        frame.polyline(svg, &points, THRESHOLD, 1.6, Some(THRESHOLD_DASH));
    }

    /// Impulses: vertical segments from the value before the jump to the value after.
    fn draw_impulses(&self, frame: &Frame, svg: &mut String) {
        let _ = writeln!(svg, r#"<g stroke="{IMPULSE}" stroke-width="1.8">"#);
        for e in self.events {
            if let (Some(t), Some(before), Some(after)) =
                (e.t_impulse, e.norm_before_impulse, e.norm_after_impulse)
            {
                let _ = writeln!(
                    svg,
                    r#"<line x1="{0:.2}" y1="{1:.2}" x2="{0:.2}" y2="{2:.2}"/>"#,
                    frame.x(t),
                    frame.y(before),
                    frame.y(after)
                );
            }
        }
        let _ = writeln!(svg, "</g>");
    }

    /// Event times, each a dot on the curve.
    fn draw_events(&self, frame: &Frame, svg: &mut String) {
        let _ = writeln!(svg, r#"<g fill="{EVENT}">"#);
        for e in self.events {
            let _ = writeln!(
                svg,
                r#"<circle cx="{:.2}" cy="{:.2}" r="2.4"/>"#,
                frame.x(e.t_event),
                frame.y(e.norm_at_event)
            );
        }
        let _ = writeln!(svg, "</g>");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn figure_has_every_element() {
        let events = [EventRecord {
            k: 1,
            t_event: 1.0,
            t_impulse: Some(1.05),
            norm_at_event: 0.27,
            norm_before_impulse: Some(0.3),
            norm_after_impulse: Some(0.1),
            real_delay: Some(0.05),
        }];
        let traj: Vec<TrajectoryPoint> = [
            (0.0, 0.245),
            (1.0, 0.27),
            (1.05, 0.3),
            (1.05, 0.1),
            (2.0, 0.2),
        ]
        .into_iter()
        .map(|(t, v)| TrajectoryPoint {
            t,
            x: vec![v, 0.0, 0.0],
            v,
        })
        .collect();
        let svg = TrajectoryFigure {
            title: "ETM1 <test>",
            trajectory: &traj,
            events: &events,
            line: ThresholdLine { a: 0.294, b: 0.1 },
            horizon: 2.0,
        }
        .to_svg();
        assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
        assert!(svg.contains("ETM1 &lt;test&gt;"));
        assert!(svg.contains("model time t [s]"));
        assert_eq!(svg.matches("<circle").count(), 2); // the event and the legend's marker
        assert!(svg.contains("stroke-dasharray"));
    }

    /// The value of `attr` on every element named `tag`, in document order.
    fn attribute(svg: &str, tag: &str, attr: &str) -> Vec<String> {
        svg.split(&format!("<{tag} "))
            .skip(1)
            .filter_map(|e| {
                let e = format!(" {e}");
                let start = e.find(&format!(" {attr}=\""))? + attr.len() + 3;
                Some(e[start..].split('"').next()?.to_string())
            })
            .collect()
    }

    #[test]
    fn the_paper_figure_is_drawn_on_the_paper_page_with_both_curves() {
        let traj: Vec<TrajectoryPoint> = (0..=10)
            .map(|j| {
                let t = j as f64 * 0.5;
                TrajectoryPoint {
                    t,
                    x: vec![0.2],
                    v: 0.2 + 0.01 * j as f64,
                }
            })
            .collect();
        let line = ThresholdLine { a: 0.294, b: 0.1 };
        let svg = TrajectoryFigure {
            title: "etm1: a = 0.294",
            trajectory: &traj,
            events: &[],
            line,
            horizon: 5.0,
        }
        .to_svg();
        assert!(svg.contains(r#"width="720" height="420""#));
        assert!(svg.contains(r#"font-size="15">etm1: a = 0.294</text>"#));
        assert!(svg.contains(">V(x(t)) = ||x(t)||</text>"));
        // The threshold (dashed, 401 points) and the norm (one point per trajectory point).
        let polylines = attribute(&svg, "polyline", "points");
        assert_eq!(polylines.len(), 2);
        assert_eq!(polylines[0].split(' ').count(), 401);
        assert_eq!(polylines[1].split(' ').count(), traj.len());
        // The norm rises, so its last point is above (a smaller SVG y than) its first.
        let y = |p: &str| p.split(',').nth(1).unwrap().parse::<f64>().unwrap();
        let norm: Vec<&str> = polylines[1].split(' ').collect();
        assert!(y(norm[norm.len() - 1]) < y(norm[0]));
        // Time ticks every 0.5 or 1 s up to the horizon, V ticks from 0 past a = 0.294.
        for tick in [">0<", ">1<", ">5<", ">0.3<"] {
            assert!(svg.contains(tick), "{tick}");
        }
        for text in [
            ">||x(t)||<",
            ">threshold a e^(-bt)<",
            ">impulse at t_k + tau<",
            ">event t_k<",
        ] {
            assert!(svg.contains(text), "{text}");
        }
        // No events: only the legend's dot.
        assert_eq!(svg.matches("<circle").count(), 1);
    }
}
