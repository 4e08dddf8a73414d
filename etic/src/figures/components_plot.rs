//! The trajectory per component as SVG: every state component `x_i(t)` of a one-process run
//! against model time, with the impulse times marked.

use crate::closed_loop::simulate::{EventRecord, TrajectoryPoint};
use crate::figures::frame::{linear_ticks, Frame, LegendEntry, Symbol, MARK, PALETTE};
use std::fmt::Write as _;

/// What the figure shows.
pub struct ComponentsFigure<'a> {
    /// Title line.
    pub title: &'a str,
    /// Points in time order; two at each impulse time (before and after the jump).
    pub trajectory: &'a [TrajectoryPoint],
    /// Events: the times of their impulses are marked.
    pub events: &'a [EventRecord],
    /// Right end of the time axis.
    pub horizon: f64,
}

/// Dash pattern of the impulse marks: the jumps themselves show in the curves.
const IMPULSE_DASH: &str = "2 3";

impl ComponentsFigure<'_> {
    /// The SVG document.
    pub fn to_svg(&self) -> String {
        let dim = self.trajectory.first().map_or(0, |p| p.x.len());
        let impulses: Vec<f64> = self.events.iter().filter_map(|e| e.t_impulse).collect();
        let frame = self.frame(dim, impulses.len());
        let (y_lo, y_hi) = frame.y_range;

        let mut svg = String::new();
        frame.open(&mut svg, self.title);
        frame.grid(
            &mut svg,
            &linear_ticks(0.0, self.horizon, 8.0),
            &linear_ticks(y_lo, y_hi, 6.0),
        );
        // Zero, when on the axis: where the controlled state is headed.
        if y_lo < 0.0 && y_hi > 0.0 {
            let y = frame.y(0.0);
            let _ = writeln!(
                svg,
                r##"<line x1="{}" y1="{y:.2}" x2="{:.2}" y2="{y:.2}" stroke="#b0b0b0"/>"##,
                frame.left,
                frame.right_edge()
            );
        }
        for t in &impulses {
            let x = frame.x(*t);
            let _ = writeln!(
                svg,
                r#"<line x1="{x:.2}" y1="{}" x2="{x:.2}" y2="{:.2}" stroke="{MARK}" stroke-width="0.9" stroke-dasharray="{IMPULSE_DASH}"/>"#,
                frame.top,
                frame.x_axis()
            );
        }
        for i in 0..dim {
            let points: Vec<(f64, f64)> = self
                .trajectory
                .iter()
                .filter_map(|p| {
                    let v = p.x.get(i).filter(|v| v.is_finite())?;
                    Some((frame.x(p.t), frame.y(*v)))
                })
                .collect();
            frame.polyline(&mut svg, &points, colour(i), 1.3, None);
        }
        frame.axes(&mut svg, "model time t [s]", "state x_i(t) [units of x]");
        frame.close(&mut svg);
        svg
    }

    /// Time across, every component's range with a margin up, a legend entry per component.
    fn frame(&self, dim: usize, impulses: usize) -> Frame {
        let (lo, hi) = self
            .trajectory
            .iter()
            .flat_map(|p| p.x.iter().copied())
            .filter(|v| v.is_finite())
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| {
                (l.min(v), h.max(v))
            });
        let (lo, hi) = if lo <= hi { (lo, hi) } else { (-1.0, 1.0) };
        let pad = (hi - lo) * 0.06;
        let mut legend: Vec<LegendEntry> = (0..dim)
            .map(|i| {
                LegendEntry::new(
                    Symbol::Line {
                        colour: colour(i),
                        dash: None,
                    },
                    format!("x{}", i + 1),
                )
            })
            .collect();
        legend.push(LegendEntry::new(
            Symbol::Line {
                colour: MARK,
                dash: Some(IMPULSE_DASH),
            },
            format!("impulse at t_k + tau ({impulses})"),
        ));
        Frame::new((0.0, self.horizon), (lo - pad, hi + pad), false, legend)
    }
}

fn colour(i: usize) -> &'static str {
    PALETTE[i % PALETTE.len()]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn event(k: u64, t: f64) -> EventRecord {
        EventRecord {
            k,
            t_event: t,
            t_impulse: Some(t + 0.05),
            norm_at_event: 0.27,
            norm_before_impulse: Some(0.3),
            norm_after_impulse: Some(0.1),
            real_delay: Some(0.05),
        }
    }

    fn trajectory(dim: usize) -> Vec<TrajectoryPoint> {
        (0..=20)
            .map(|j| {
                let t = j as f64 * 0.1;
                TrajectoryPoint {
                    t,
                    x: (0..dim).map(|i| (t + i as f64).sin()).collect(),
                    v: 0.0,
                }
            })
            .collect()
    }

    #[test]
    fn every_component_has_a_curve_and_a_legend_entry() {
        for dim in [1, 3, 8] {
            let traj = trajectory(dim);
            let svg = ComponentsFigure {
                title: "ETM1 <components>",
                trajectory: &traj,
                events: &[event(1, 0.5), event(2, 1.2)],
                horizon: 2.0,
            }
            .to_svg();
            assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
            assert!(svg.contains(r#"width="500" height="320""#));
            assert!(svg.contains("ETM1 &lt;components&gt;"));
            assert!(svg.contains("model time t [s]") && svg.contains("state x_i(t) [units of x]"));
            assert_eq!(svg.matches("<polyline").count(), dim, "dim {dim}");
            for i in 1..=dim {
                assert!(svg.contains(&format!(">x{i}</text>")), "dim {dim}: x{i}");
            }
            assert!(svg.contains("impulse at t_k + tau (2)"));
            // Two impulse marks and the legend's.
            assert_eq!(svg.matches(r#"stroke-dasharray="2 3""#).count(), 3);
        }
    }

    #[test]
    fn an_empty_or_flat_trajectory_still_draws() {
        let svg = ComponentsFigure {
            title: "t",
            trajectory: &[],
            events: &[],
            horizon: 1.0,
        }
        .to_svg();
        assert!(svg.trim_end().ends_with("</svg>"));
        let flat: Vec<TrajectoryPoint> = (0..3)
            .map(|j| TrajectoryPoint {
                t: j as f64,
                x: vec![0.0],
                v: 0.0,
            })
            .collect();
        let svg = ComponentsFigure {
            title: "t",
            trajectory: &flat,
            events: &[],
            horizon: 2.0,
        }
        .to_svg();
        assert!(!svg.contains("NaN") && !svg.contains("inf"));
    }
}
