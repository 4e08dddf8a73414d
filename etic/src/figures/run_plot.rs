//! Figures of a real-loop run (`etic run`) as SVG: the histogram of the realised delays against
//! `tau` and `tau_max`, and the per-hop latency percentiles on HdrHistogram's nines scale.

use crate::figures::frame::{
    count_ticks, decades, linear_ticks, log_ticks, trim_number, xml_escape, Frame, LegendEntry,
    Symbol, VerticalMark, MARK, PALETTE,
};
use crate::report::run::RunReport;
use etic_common::ipc::latency::LatencySummary;
use std::fmt::Write as _;

/// Bins of the delay histogram across the axis.
const DELAY_BINS: usize = 50;
const BAR: &str = "#1f77b4";
const BOUND: &str = "#d62728";

/// The histogram of every applied impulse's real delay `t_impulse - t_k`.
pub struct RealDelayFigure<'a> {
    /// Title line.
    pub title: &'a str,
    /// The real delay of every applied impulse [model s].
    pub delays: &'a [f64],
    /// Events whose impulse was never applied (lost, or pending at the end): not in `delays`.
    pub not_applied: usize,
    /// The nominal delay.
    pub tau: f64,
    /// The theorem's admissible delay (`None`: no delay is admissible).
    pub tau_max: Option<f64>,
}

impl<'a> RealDelayFigure<'a> {
    /// The figure of a run report; `delays` is filled from it by `real_delays`.
    pub fn of(title: &'a str, report: &RunReport, delays: &'a [f64]) -> Self {
        Self {
            title,
            delays,
            not_applied: report.events.len() - delays.len().min(report.events.len()),
            tau: report.params.scenario.trigger.tau.unwrap_or(0.0),
            tau_max: report.verdict.tau_max,
        }
    }

    /// The SVG document.
    pub fn to_svg(&self) -> String {
        let delays: Vec<f64> = self
            .delays
            .iter()
            .copied()
            .filter(|d| d.is_finite())
            .collect();
        let histogram = DelayHistogram::of(&delays, self.tau, [Some(self.tau), self.tau_max]);
        let frame = Frame::new(
            histogram.x_range,
            (0.0, histogram.top),
            false,
            self.legend(&delays),
        );
        let mut svg = String::new();
        frame.open(&mut svg, self.title);
        let (x_lo, x_hi) = frame.x_range;
        frame.grid(
            &mut svg,
            &linear_ticks(x_lo, x_hi, 5.0),
            &count_ticks(histogram.top),
        );
        histogram.draw_bars(&frame, &mut svg);
        // On rows of their own: tau and tau_max can be a few pixels apart.
        let mark = |at, colour, label, row| VerticalMark {
            at,
            colour,
            dash: "5 3",
            label,
            row,
        };
        frame.vertical_mark(&mut svg, &mark(self.tau, MARK, "tau", 0));
        if let Some(m) = self.tau_max {
            frame.vertical_mark(&mut svg, &mark(m, BOUND, "tau_max", 1));
        }
        frame.axes(&mut svg, "real delay t_impulse - t_k [model s]", "impulses");
        frame.close(&mut svg);
        svg
    }

    /// The bars, tau, tau_max, the largest delay's slack and what is not drawn.
    fn legend(&self, delays: &[f64]) -> Vec<LegendEntry> {
        let mut legend = vec![LegendEntry::new(
            Symbol::Bar { colour: BAR },
            format!("real delays ({} impulses)", delays.len()),
        )];
        legend.push(LegendEntry::new(
            Symbol::Line {
                colour: MARK,
                dash: Some("5 3"),
            },
            format!("tau = {}", trim_number(self.tau)),
        ));
        legend.push(match self.tau_max {
            Some(m) => LegendEntry::new(
                Symbol::Line {
                    colour: BOUND,
                    dash: Some("5 3"),
                },
                format!("tau_max (Theorem) = {}", trim_number(m)),
            ),
            None => LegendEntry::new(Symbol::None, "tau_max (Theorem): no delay is admissible"),
        });
        if let (Some(m), Some(max)) = (self.tau_max, delays.iter().copied().reduce(f64::max)) {
            legend.push(LegendEntry::new(
                Symbol::None,
                format!("max {:.5}, slack {:.5}", max, m - max),
            ));
        }
        if self.not_applied > 0 {
            legend.push(LegendEntry::new(
                Symbol::None,
                format!("{} events without an applied impulse", self.not_applied),
            ));
        }
        legend
    }
}

/// The delays counted in bins of equal width, one edge on `tau`.
struct DelayHistogram {
    /// The x axis: the delays and the marks, with a margin.
    x_range: (f64, f64),
    /// Where the bins' edges start.
    tau: f64,
    /// Width of a bin.
    bin: f64,
    /// Count per bin index from `tau`.
    counts: std::collections::BTreeMap<i64, u64>,
    /// The y axis's top: a little over the tallest bar.
    top: f64,
}

impl DelayHistogram {
    /// The histogram of `delays`, over an axis that also covers the `marks`, so the slack is
    /// seen at a glance.
    fn of(delays: &[f64], tau: f64, marks: [Option<f64>; 2]) -> Self {
        let (lo, hi) = delays
            .iter()
            .copied()
            .chain(marks.into_iter().flatten())
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| {
                (l.min(v), h.max(v))
            });
        let span = if hi > lo {
            hi - lo
        } else {
            lo.abs().max(1e-3) * 0.2
        };
        let (x_lo, x_hi) = (lo - span * 0.08, hi + span * 0.08);
        // Bins have an edge on tau, so the bar of the delays at tau starts there.
        let bin = (x_hi - x_lo) / DELAY_BINS as f64;
        let mut counts = std::collections::BTreeMap::<i64, u64>::new();
        for d in delays {
            *counts.entry(((d - tau) / bin).floor() as i64).or_default() += 1;
        }
        let top = counts.values().copied().max().unwrap_or(0).max(1) as f64 * 1.15;
        Self {
            x_range: (x_lo, x_hi),
            tau,
            bin,
            counts,
            top,
        }
    }

    /// A bar per non-empty bin, its count in its tooltip.
    fn draw_bars(&self, frame: &Frame, svg: &mut String) {
        let base = frame.x_axis();
        for (&i, &n) in &self.counts {
            let x0 = frame.x(self.tau + i as f64 * self.bin);
            let x1 = frame.x(self.tau + (i + 1) as f64 * self.bin);
            let y = frame.y(n as f64);
            let _ = writeln!(
                svg,
                r#"<rect x="{x0:.2}" y="{y:.2}" width="{:.2}" height="{:.2}" fill="{BAR}"><title>{n}</title></rect>"#,
                (x1 - x0 - 0.6).max(0.6),
                base - y
            );
        }
    }
}

/// The real delay of every applied impulse of a run, in event order.
pub fn real_delays(report: &RunReport) -> Vec<f64> {
    report
        .events
        .iter()
        .filter_map(|e| e.event.real_delay)
        .collect()
}

/// One hop's latency summary, as the run report keeps it.
pub struct Hop<'a> {
    /// What the hop is, for the legend.
    pub name: &'a str,
    /// Its summary in nanoseconds (`None`: not measured).
    pub summary: Option<LatencySummary>,
}

/// Per-hop latency against percentile, from the report's summaries: the merged report keeps min,
/// p50, p90, p99, p99.9, p99.99 and max of each hop, not the whole distribution, so the curves go
/// through those points. (The processes' `.hgrm` files, written with `--histograms DIR`, have
/// the whole distribution; HdrHistogram's plotters read them.)
pub struct LatencyFigure<'a> {
    /// Title line.
    pub title: &'a str,
    /// The hops, each a curve.
    pub hops: &'a [Hop<'a>],
}

/// Where a percentile sits on the nines scale: `-log10(1 - q)`, so 90 % is 1, 99 % is 2.
fn nines(q: f64) -> f64 {
    -(1.0 - q).log10()
}

/// The max has no place on the nines scale (it is at 100 %); it gets a column of its own.
const MAX_COLUMN: f64 = 4.7;

/// A summary's points: (x on the nines scale, value in us), min to p99.99, then the max.
type PercentilePoints = [(f64, f64); 7];

/// The points of a summary.
fn percentile_points(s: &LatencySummary) -> PercentilePoints {
    let us = |ns: u64| ns as f64 / 1e3;
    [
        (0.0, us(s.min)),
        (nines(0.5), us(s.p50)),
        (nines(0.9), us(s.p90)),
        (nines(0.99), us(s.p99)),
        (nines(0.999), us(s.p999)),
        (nines(0.9999), us(s.p9999)),
        (MAX_COLUMN, us(s.max)),
    ]
}

impl<'a> LatencyFigure<'a> {
    /// The four hops of a run report: state, snapshot, impulse and the actuator's fire error.
    pub fn hops_of(report: &RunReport) -> [Hop<'static>; 4] {
        let l = &report.latency;
        [
            Hop {
                name: "state: plant to trigger",
                summary: l.state,
            },
            Hop {
                name: "snapshot: trigger to actuator",
                summary: l.snapshot,
            },
            Hop {
                name: "impulse: actuator to plant",
                summary: l.impulse,
            },
            Hop {
                name: "fire error: send - target",
                summary: l.fire_error,
            },
        ]
    }

    /// The SVG document.
    pub fn to_svg(&self) -> String {
        let measured = self.measured();
        let (lo, hi) = value_decades(&measured);
        let frame = Frame::new(
            (0.0, MAX_COLUMN + 0.3),
            (lo, hi),
            true,
            self.legend(zeros(&measured)),
        );
        let mut svg = String::new();
        frame.open(&mut svg, self.title);
        let x_ticks: Vec<(f64, String)> = [
            (0.0, "0 %"),
            (1.0, "90 %"),
            (2.0, "99 %"),
            (3.0, "99.9 %"),
            (4.0, "99.99 %"),
            (MAX_COLUMN, "max"),
        ]
        .into_iter()
        .map(|(x, l)| (x, l.to_string()))
        .collect();
        frame.grid(&mut svg, &x_ticks, &log_ticks(lo, hi));
        for hop in &measured {
            draw_hop(&frame, &mut svg, hop);
        }
        frame.axes(
            &mut svg,
            "percentile (HdrHistogram nines scale)",
            "one-way latency [us]",
        );
        frame.close(&mut svg);
        svg
    }

    /// The hops that have a summary with samples: their index (for the colour), name and points.
    fn measured(&self) -> Vec<MeasuredHop<'_>> {
        self.hops
            .iter()
            .enumerate()
            .filter_map(|(index, h)| {
                h.summary.filter(|s| s.count > 0).map(|s| MeasuredHop {
                    index,
                    name: h.name,
                    points: percentile_points(&s),
                })
            })
            .collect()
    }

    /// An entry per hop, measured or not, what the points are, and how many zeros are left out.
    fn legend(&self, zeros: usize) -> Vec<LegendEntry> {
        let mut legend: Vec<LegendEntry> = self
            .hops
            .iter()
            .enumerate()
            .map(|(i, h)| {
                let text = match h.summary {
                    Some(s) if s.count > 0 => format!("{} (n = {})", h.name, s.count),
                    _ => format!("{} (not measured)", h.name),
                };
                LegendEntry::new(Symbol::LineDot { colour: colour(i) }, text)
            })
            .collect();
        legend.push(LegendEntry::new(
            Symbol::None,
            "points: min, p50, p90, p99, p99.9, p99.99, max of each histogram",
        ));
        if zeros > 0 {
            legend.push(LegendEntry::new(
                Symbol::None,
                format!("{zeros} values of 0 not drawn (log axis)"),
            ));
        }
        legend
    }
}

/// A hop with samples, ready to draw.
struct MeasuredHop<'a> {
    /// Its place among the figure's hops, which picks its colour.
    index: usize,
    /// Its name, for the tooltip.
    name: &'a str,
    /// Its points on the nines scale.
    points: PercentilePoints,
}

/// Whole decades covering every positive value of the hops (1 to 1000 us if there is none).
fn value_decades(measured: &[MeasuredHop]) -> (f64, f64) {
    let (lo, hi) = measured
        .iter()
        .flat_map(|h| h.points.iter().map(|q| q.1))
        .filter(|v| *v > 0.0 && v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| {
            (l.min(v), h.max(v))
        });
    if lo <= hi {
        decades(lo, hi)
    } else {
        (1.0, 1000.0)
    }
}

/// How many values are zero: a fire error rounded to 0 ns, or a negative one recorded as 0, has
/// no place on a log axis, so it is left out and the legend says so.
fn zeros(measured: &[MeasuredHop]) -> usize {
    measured
        .iter()
        .flat_map(|h| h.points.iter())
        .filter(|q| q.1 <= 0.0)
        .count()
}

/// A hop's curve through its percentiles, dotted on to its max, and a dot at each point.
fn draw_hop(frame: &Frame, svg: &mut String, hop: &MeasuredHop) {
    let c = colour(hop.index);
    let at = |&(x, v): &(f64, f64)| (v > 0.0).then(|| (frame.x(x), frame.y(v)));
    let (percentiles, max) = hop.points.split_at(hop.points.len() - 1);
    let on_scale: Vec<(f64, f64)> = percentiles.iter().filter_map(at).collect();
    let max = max.first().and_then(at);
    frame.polyline(svg, &on_scale, c, 1.5, None);
    // Dotted to the max: its column is off the nines scale.
    if let (Some(last), Some(m)) = (on_scale.last(), max) {
        frame.polyline(svg, &[*last, m], c, 1.2, Some("2 3"));
    }
    let _ = write!(svg, r#"<g fill="{c}">"#);
    for (x, y) in on_scale.iter().chain(max.iter()) {
        let _ = write!(svg, r#"<circle cx="{x:.2}" cy="{y:.2}" r="2.6"/>"#);
    }
    let _ = writeln!(svg, "<title>{}</title></g>", xml_escape(hop.name));
}

fn colour(i: usize) -> &'static str {
    PALETTE[i % PALETTE.len()]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn summary(scale: u64) -> LatencySummary {
        LatencySummary {
            count: 1000,
            p50: 20 * scale,
            p90: 40 * scale,
            p99: 300 * scale,
            p999: 600 * scale,
            p9999: 900 * scale,
            max: 1000 * scale,
            min: 5 * scale,
        }
    }

    #[test]
    fn the_delay_histogram_counts_every_delay_and_marks_tau_and_tau_max() {
        let delays = [0.0501, 0.0502, 0.0502, 0.0503, 0.0512];
        let svg = RealDelayFigure {
            title: "etic run <x>",
            delays: &delays,
            not_applied: 1,
            tau: 0.05,
            tau_max: Some(0.057818),
        }
        .to_svg();
        assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
        assert!(svg.contains(r#"width="500" height="320""#));
        assert!(svg.contains("etic run &lt;x&gt;"));
        assert!(svg.contains("real delay t_impulse - t_k [model s]") && svg.contains(">impulses<"));
        assert!(svg.contains("real delays (5 impulses)"));
        assert!(svg.contains("tau = 0.05") && svg.contains("tau_max (Theorem) = 0.0578"));
        assert!(svg.contains(">tau</text>") && svg.contains(">tau_max</text>"));
        assert!(svg.contains("1 events without an applied impulse"));
        assert!(svg.contains("slack 0.00662"));
        // The two marked lines and their legend entries.
        assert_eq!(svg.matches(r#"stroke-dasharray="5 3""#).count(), 4);
        // Bars hold every delay: the counts in their titles add up.
        let total: u64 = svg
            .split("<title>")
            .skip(1)
            .filter_map(|s| s.split('<').next()?.parse::<u64>().ok())
            .sum();
        assert_eq!(total, 5);
    }

    #[test]
    fn a_delay_histogram_without_impulses_or_bound_still_draws() {
        let svg = RealDelayFigure {
            title: "t",
            delays: &[],
            not_applied: 0,
            tau: 0.05,
            tau_max: None,
        }
        .to_svg();
        assert!(svg.contains("no delay is admissible") && svg.contains("(0 impulses)"));
        assert!(!svg.contains("NaN") && !svg.contains("inf"));
    }

    #[test]
    fn the_latency_figure_has_a_curve_per_hop_on_the_nines_scale() {
        let hops = [
            Hop {
                name: "state: plant to trigger",
                summary: Some(summary(1000)),
            },
            Hop {
                name: "fire error: send - target",
                summary: Some(LatencySummary {
                    min: 0,
                    ..summary(10)
                }),
            },
            Hop {
                name: "impulse: actuator to plant",
                summary: None,
            },
        ];
        let svg = LatencyFigure {
            title: "latency",
            hops: &hops,
        }
        .to_svg();
        assert!(svg.trim_end().ends_with("</svg>"));
        assert!(svg.contains("one-way latency [us]") && svg.contains("nines scale"));
        for tick in ["0 %", "90 %", "99 %", "99.9 %", "99.99 %", ">max<"] {
            assert!(svg.contains(tick), "{tick}");
        }
        assert!(svg.contains("state: plant to trigger (n = 1000)"));
        assert!(svg.contains("impulse: actuator to plant (not measured)"));
        assert!(svg.contains("1 values of 0 not drawn (log axis)"));
        // Two measured hops: a solid and a dotted curve each, 7 + 6 points, and three legend dots.
        assert_eq!(svg.matches("<polyline").count(), 4);
        assert_eq!(svg.matches("<circle").count(), 7 + 6 + 3);
        // Whole decades from the smallest drawn value (200 ns) to the largest (1000 us).
        assert!(svg.contains(">0.1<") && svg.contains(">1000<") && !svg.contains(">0.01<"));
    }

    #[test]
    fn nines_put_the_percentiles_on_whole_numbers() {
        assert!((nines(0.9) - 1.0).abs() < 1e-12);
        assert!((nines(0.999) - 3.0).abs() < 1e-9);
        assert_eq!(nines(0.0), 0.0);
    }
}
