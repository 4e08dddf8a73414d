//! The paper's figure as SVG: `||x(t)||` against the threshold line `a e^{-bt}`, impulses as
//! vertical segments, event times marked.

use crate::figures::frame::{tick_step, trim_number, xml_escape};
use crate::simulate::{EventRecord, TrajectoryPoint};
use etic_common::theory::ThresholdLine;
use std::fmt::Write as _;

const WIDTH: f64 = 720.0;
const HEIGHT: f64 = 420.0;
const LEFT: f64 = 70.0;
const RIGHT: f64 = 20.0;
const TOP: f64 = 40.0;
const BOTTOM: f64 = 55.0;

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
        let v_max = self
            .trajectory
            .iter()
            .map(|p| p.v)
            .filter(|v| v.is_finite())
            .fold(self.line.a, f64::max)
            * 1.08;
        let plot_w = WIDTH - LEFT - RIGHT;
        let plot_h = HEIGHT - TOP - BOTTOM;
        let sx = |t: f64| LEFT + t / self.horizon * plot_w;
        let sy = |v: f64| TOP + plot_h - (v / v_max).clamp(0.0, 1.0) * plot_h;

        let mut svg = String::new();
        let _ = writeln!(
            svg,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{WIDTH}" height="{HEIGHT}" viewBox="0 0 {WIDTH} {HEIGHT}" font-family="Helvetica, Arial, sans-serif" font-size="13">"#
        );
        let _ = writeln!(
            svg,
            r#"<rect width="{WIDTH}" height="{HEIGHT}" fill="white"/>"#
        );
        let _ = writeln!(
            svg,
            r#"<text x="{}" y="24" text-anchor="middle" font-size="15">{}</text>"#,
            WIDTH / 2.0,
            xml_escape(self.title)
        );

        // Axes, ticks and grid.
        let _ = writeln!(
            svg,
            r#"<g stroke="black" stroke-width="1"><line x1="{LEFT}" y1="{0}" x2="{1}" y2="{0}"/><line x1="{LEFT}" y1="{TOP}" x2="{LEFT}" y2="{0}"/></g>"#,
            TOP + plot_h,
            LEFT + plot_w
        );
        let t_step = tick_step(self.horizon, 8.0);
        let mut t = 0.0;
        while t <= self.horizon * (1.0 + 1e-9) {
            let x = sx(t);
            let _ = writeln!(
                svg,
                r##"<line x1="{x:.2}" y1="{TOP}" x2="{x:.2}" y2="{0}" stroke="#e4e4e4"/><text x="{x:.2}" y="{1}" text-anchor="middle">{2}</text>"##,
                TOP + plot_h,
                TOP + plot_h + 18.0,
                trim_number(t)
            );
            t += t_step;
        }
        let v_step = tick_step(v_max, 6.0);
        let mut v = 0.0;
        while v <= v_max {
            let y = sy(v);
            let _ = writeln!(
                svg,
                r##"<line x1="{LEFT}" y1="{y:.2}" x2="{0}" y2="{y:.2}" stroke="#e4e4e4"/><text x="{1}" y="{2:.2}" text-anchor="end">{3}</text>"##,
                LEFT + plot_w,
                LEFT - 6.0,
                y + 4.0,
                trim_number(v)
            );
            v += v_step;
        }
        let _ = writeln!(
            svg,
            r#"<text x="{}" y="{}" text-anchor="middle">model time t [s]</text>"#,
            LEFT + plot_w / 2.0,
            HEIGHT - 12.0
        );
        let _ = writeln!(
            svg,
            r#"<text transform="translate(18 {}) rotate(-90)" text-anchor="middle">V(x(t)) = ||x(t)||</text>"#,
            TOP + plot_h / 2.0
        );

        // Threshold line a e^{-bt}.
        let mut path = String::new();
        for i in 0..=400 {
            let t = self.horizon * i as f64 / 400.0;
            let _ = write!(path, "{:.2},{:.2} ", sx(t), sy(self.line.at(t)));
        }
        let _ = writeln!(
            svg,
            r##"<polyline points="{path}" fill="none" stroke="#d62728" stroke-width="1.6" stroke-dasharray="6 4"/>"##
        );

        // The state norm.
        let mut path = String::new();
        for p in self.trajectory {
            let _ = write!(path, "{:.2},{:.2} ", sx(p.t), sy(p.v));
        }
        let _ = writeln!(
            svg,
            r##"<polyline points="{path}" fill="none" stroke="#1f77b4" stroke-width="1.3"/>"##
        );

        // Impulses: vertical segments from the value before the jump to the value after.
        let _ = writeln!(svg, r##"<g stroke="#2ca02c" stroke-width="1.8">"##);
        for e in self.events {
            if let (Some(t), Some(before), Some(after)) =
                (e.t_impulse, e.norm_before_impulse, e.norm_after_impulse)
            {
                let _ = writeln!(
                    svg,
                    r#"<line x1="{0:.2}" y1="{1:.2}" x2="{0:.2}" y2="{2:.2}"/>"#,
                    sx(t),
                    sy(before),
                    sy(after)
                );
            }
        }
        let _ = writeln!(svg, "</g>");

        // Event times.
        let _ = writeln!(svg, r##"<g fill="#ff7f0e">"##);
        for e in self.events {
            let _ = writeln!(
                svg,
                r#"<circle cx="{:.2}" cy="{:.2}" r="2.4"/>"#,
                sx(e.t_event),
                sy(e.norm_at_event)
            );
        }
        let _ = writeln!(svg, "</g>");

        // Legend.
        let lx = LEFT + plot_w - 190.0;
        let ly = TOP + 10.0;
        let _ = writeln!(
            svg,
            r##"<g><rect x="{lx}" y="{ly}" width="182" height="82" fill="white" stroke="#999"/>
<line x1="{0}" y1="{1}" x2="{2}" y2="{1}" stroke="#1f77b4" stroke-width="1.6"/><text x="{3}" y="{4}">||x(t)||</text>
<line x1="{0}" y1="{5}" x2="{2}" y2="{5}" stroke="#d62728" stroke-width="1.6" stroke-dasharray="6 4"/><text x="{3}" y="{6}">threshold a e^(-bt)</text>
<line x1="{7}" y1="{8}" x2="{7}" y2="{9}" stroke="#2ca02c" stroke-width="1.6"/><text x="{3}" y="{10}">impulse at t_k + tau</text>
<circle cx="{7}" cy="{11}" r="3" fill="#ff7f0e"/><text x="{3}" y="{12}">event t_k</text></g>"##,
            lx + 8.0,
            ly + 14.0,
            lx + 36.0,
            lx + 44.0,
            ly + 18.0,
            ly + 33.0,
            ly + 37.0,
            lx + 22.0,
            ly + 45.0,
            ly + 57.0,
            ly + 55.0,
            ly + 70.0,
            ly + 74.0,
        );
        svg.push_str("</svg>\n");
        svg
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
}
