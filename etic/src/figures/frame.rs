//! What every figure shares: nice tick values, tick labels, text escaping, and the frame of a
//! plot (SVG header, plot area, grid, axes, labels) that the newer figures draw on.

use std::fmt::Write as _;

/// A "nice" tick step for a span, so ticks land on 1, 2 or 5 times a power of ten.
pub fn tick_step(span: f64, target_ticks: f64) -> f64 {
    let raw = span / target_ticks;
    let magnitude = 10f64.powf(raw.log10().floor());
    let residual = raw / magnitude;
    let nice = if residual < 1.5 {
        1.0
    } else if residual < 3.5 {
        2.0
    } else if residual < 7.5 {
        5.0
    } else {
        10.0
    };
    nice * magnitude
}

/// Ticks of a step from `tick_step` that fall inside `[lo, hi]`.
pub fn ticks(lo: f64, hi: f64, target: f64) -> Vec<f64> {
    let span = hi - lo;
    if !(span.is_finite() && span > 0.0) {
        return vec![lo];
    }
    let step = tick_step(span, target);
    // A hair of slack, so an end that is a multiple of the step (0.3 / 0.05 = 5.999..) keeps
    // its tick.
    let first = (lo / step - 1e-9).ceil() as i64;
    let last = (hi / step + 1e-9).floor() as i64;
    // Ticks from an integer index, so rounding does not accumulate along the axis.
    (first..=last).map(|i| i as f64 * step).collect()
}

/// `v` to 4 decimals without trailing zeros, for tick labels.
pub fn trim_number(v: f64) -> String {
    let s = format!("{v:.4}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s.is_empty() || s == "-0" {
        "0".to_string()
    } else {
        s.to_string()
    }
}

/// `s` with the characters XML gives meaning to escaped, for text in a figure.
pub fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// A tick label: `trim_number` while it shows the step, else scientific notation (the state of a
/// long run falls to 1e-30).
pub fn tick_label(v: f64, step: f64) -> String {
    if v == 0.0 || (step >= 1e-4 && v.abs() < 1e6) {
        trim_number(v)
    } else {
        format!("{v:.1e}")
    }
}

/// The font stack of every figure; a PNG gets the system's sans-serif (see `png`).
pub const FONT_FAMILY: &str = "Helvetica, Arial, sans-serif";
/// Text size of the newer figures, readable at 500 x 320 px.
pub const FONT_SIZE: f64 = 11.0;
/// Width of a character at `FONT_SIZE`, for laying out legends: DejaVu Sans, among the wider
/// faces, averages 5.3 px on our legends' text.
const CHAR_WIDTH: f64 = 5.6;
/// Height of a legend row.
const LEGEND_ROW: f64 = 15.0;

/// Colours that stay apart from each other on screen and in print (matplotlib's tab10,
/// without its grey, kept for marks that are not data).
pub const PALETTE: [&str; 9] = [
    "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#bcbd22",
    "#17becf",
];
/// The colour of marks that are not data (impulse times, bounds).
pub const MARK: &str = "#555555";

/// How a legend entry is drawn.
#[derive(Debug, Clone, PartialEq)]
pub enum Symbol {
    /// A line segment, dashed when `dash` is set (an SVG dash array).
    Line {
        /// Stroke colour.
        colour: &'static str,
        /// Dash array, e.g. "5 3".
        dash: Option<&'static str>,
    },
    /// A filled square (for bars).
    Bar {
        /// Fill colour.
        colour: &'static str,
    },
    /// A line with a dot on it (a curve through points).
    LineDot {
        /// Colour of both.
        colour: &'static str,
    },
    /// Text alone.
    None,
}

/// One entry of a legend.
#[derive(Debug, Clone, PartialEq)]
pub struct LegendEntry {
    /// Its symbol.
    pub symbol: Symbol,
    /// Its text.
    pub text: String,
}

impl LegendEntry {
    /// An entry.
    pub fn new(symbol: Symbol, text: impl Into<String>) -> Self {
        Self {
            symbol,
            text: text.into(),
        }
    }

    fn width(&self) -> f64 {
        let symbol = if self.symbol == Symbol::None {
            0.0
        } else {
            24.0
        };
        symbol + self.text.chars().count() as f64 * CHAR_WIDTH + 14.0
    }
}

/// The plot area of a figure and the map from data to SVG coordinates. The legend goes in rows
/// under the x axis label, so it never covers data.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Figure width [px].
    pub width: f64,
    /// Figure height [px].
    pub height: f64,
    /// Margin left of the plot area (tick labels and the y label).
    pub left: f64,
    /// Margin right of it.
    pub right: f64,
    /// Margin above it (the title).
    pub top: f64,
    /// Data range of the x axis.
    pub x_range: (f64, f64),
    /// Data range of the y axis (both positive when `y_log`).
    pub y_range: (f64, f64),
    /// Logarithmic y axis.
    pub y_log: bool,
    /// The legend, laid out in rows.
    legend: Vec<Vec<LegendEntry>>,
}

impl Frame {
    /// A frame of the newer figures' size (500 x 320 px) with its legend laid out in rows.
    pub fn new(
        x_range: (f64, f64),
        y_range: (f64, f64),
        y_log: bool,
        legend: Vec<LegendEntry>,
    ) -> Self {
        let (width, left, right) = (500.0, 58.0, 14.0);
        let mut rows: Vec<Vec<LegendEntry>> = Vec::new();
        let mut used = f64::INFINITY;
        let room = width - 24.0;
        for entry in legend {
            let w = entry.width();
            if used + w > room {
                rows.push(Vec::new());
                used = 0.0;
            }
            used += w;
            if let Some(row) = rows.last_mut() {
                row.push(entry);
            }
        }
        Self {
            width,
            height: 320.0,
            left,
            right,
            top: 30.0,
            x_range: widen(x_range),
            y_range: if y_log { y_range } else { widen(y_range) },
            y_log,
            legend: rows,
        }
    }

    /// The bottom edge of the plot area: the x axis.
    pub fn x_axis(&self) -> f64 {
        // Tick labels, the axis label, then the legend rows.
        self.height - 40.0 - LEGEND_ROW * self.legend.len() as f64
    }

    /// The right edge of the plot area.
    pub fn right_edge(&self) -> f64 {
        self.width - self.right
    }

    /// The SVG x of a data x, clamped to the plot area.
    pub fn x(&self, v: f64) -> f64 {
        let (lo, hi) = self.x_range;
        let f = ((v - lo) / (hi - lo)).clamp(0.0, 1.0);
        self.left + f * (self.right_edge() - self.left)
    }

    /// The SVG y of a data y, clamped to the plot area.
    pub fn y(&self, v: f64) -> f64 {
        let (lo, hi) = self.y_range;
        let f = if self.y_log {
            (v.log10() - lo.log10()) / (hi.log10() - lo.log10())
        } else {
            (v - lo) / (hi - lo)
        };
        let f = if f.is_nan() { 0.0 } else { f.clamp(0.0, 1.0) };
        self.x_axis() - f * (self.x_axis() - self.top)
    }

    /// The SVG header, a white background and the title.
    pub fn open(&self, svg: &mut String, title: &str) {
        let (w, h) = (self.width, self.height);
        let _ = writeln!(
            svg,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" font-family="{FONT_FAMILY}" font-size="{FONT_SIZE}">"#
        );
        let _ = writeln!(svg, r#"<rect width="{w}" height="{h}" fill="white"/>"#);
        let _ = writeln!(
            svg,
            r#"<text x="{}" y="18" text-anchor="middle" font-size="12">{}</text>"#,
            w / 2.0,
            xml_escape(title)
        );
    }

    /// Grid lines and tick labels, drawn first so data goes over them.
    pub fn grid(&self, svg: &mut String, x_ticks: &[(f64, String)], y_ticks: &[(f64, String)]) {
        let (top, bottom) = (self.top, self.x_axis());
        for (v, label) in x_ticks {
            let x = self.x(*v);
            let _ = writeln!(
                svg,
                r##"<line x1="{x:.2}" y1="{top}" x2="{x:.2}" y2="{bottom}" stroke="#e4e4e4"/><text x="{x:.2}" y="{:.2}" text-anchor="middle">{}</text>"##,
                bottom + 14.0,
                xml_escape(label)
            );
        }
        for (v, label) in y_ticks {
            let y = self.y(*v);
            let _ = writeln!(
                svg,
                r##"<line x1="{}" y1="{y:.2}" x2="{:.2}" y2="{y:.2}" stroke="#e4e4e4"/><text x="{:.2}" y="{:.2}" text-anchor="end">{}</text>"##,
                self.left,
                self.right_edge(),
                self.left - 5.0,
                y + 4.0,
                xml_escape(label)
            );
        }
    }

    /// The two axes and their labels (each with its unit).
    pub fn axes(&self, svg: &mut String, x_label: &str, y_label: &str) {
        let (left, top, bottom, right) = (self.left, self.top, self.x_axis(), self.right_edge());
        let _ = writeln!(
            svg,
            r#"<g stroke="black" stroke-width="1"><line x1="{left}" y1="{bottom}" x2="{right}" y2="{bottom}"/><line x1="{left}" y1="{top}" x2="{left}" y2="{bottom}"/></g>"#
        );
        let _ = writeln!(
            svg,
            r#"<text x="{:.2}" y="{:.2}" text-anchor="middle" font-size="12">{}</text>"#,
            (left + right) / 2.0,
            bottom + 31.0,
            xml_escape(x_label)
        );
        let _ = writeln!(
            svg,
            r#"<text transform="translate(15 {:.2}) rotate(-90)" text-anchor="middle" font-size="12">{}</text>"#,
            (top + bottom) / 2.0,
            xml_escape(y_label)
        );
    }

    /// The legend rows under the axis label, then the end of the document.
    pub fn close(&self, svg: &mut String) {
        for (i, row) in self.legend.iter().enumerate() {
            let y = self.x_axis() + 48.0 + LEGEND_ROW * i as f64;
            let mut x = 16.0;
            for entry in row {
                let text_x = match &entry.symbol {
                    Symbol::None => x,
                    symbol => {
                        let _ = writeln!(svg, "{}", symbol_svg(symbol, x, y - 4.0));
                        x + 24.0
                    }
                };
                let _ = writeln!(
                    svg,
                    r#"<text x="{text_x:.2}" y="{y:.2}">{}</text>"#,
                    xml_escape(&entry.text)
                );
                x += entry.width();
            }
        }
        svg.push_str("</svg>\n");
    }
}

/// A range that is not empty: a degenerate one grows about its value.
fn widen((lo, hi): (f64, f64)) -> (f64, f64) {
    if lo < hi {
        (lo, hi)
    } else {
        let d = if lo == 0.0 { 1.0 } else { lo.abs() * 0.1 };
        (lo - d, lo + d)
    }
}

fn symbol_svg(symbol: &Symbol, x: f64, y: f64) -> String {
    match symbol {
        Symbol::Line { colour, dash } => format!(
            r#"<line x1="{x:.2}" y1="{y:.2}" x2="{:.2}" y2="{y:.2}" stroke="{colour}" stroke-width="1.6"{}/>"#,
            x + 18.0,
            dash.map_or(String::new(), |d| format!(r#" stroke-dasharray="{d}""#))
        ),
        Symbol::Bar { colour } => format!(
            r#"<rect x="{:.2}" y="{:.2}" width="10" height="10" fill="{colour}"/>"#,
            x + 4.0,
            y - 5.0
        ),
        Symbol::LineDot { colour } => format!(
            r#"<line x1="{x:.2}" y1="{y:.2}" x2="{:.2}" y2="{y:.2}" stroke="{colour}" stroke-width="1.6"/><circle cx="{:.2}" cy="{y:.2}" r="2.6" fill="{colour}"/>"#,
            x + 18.0,
            x + 9.0
        ),
        Symbol::None => String::new(),
    }
}

/// Linear ticks over a range, labelled.
pub fn linear_ticks(lo: f64, hi: f64, target: f64) -> Vec<(f64, String)> {
    let step = tick_step(hi - lo, target);
    ticks(lo, hi, target)
        .into_iter()
        .map(|v| (v, tick_label(v, step)))
        .collect()
}

/// The decades covering `[lo, hi]` (both positive): the range of a log axis.
pub fn decades(lo: f64, hi: f64) -> (f64, f64) {
    let lo = 10f64.powf(lo.log10().floor());
    let hi = 10f64.powf(hi.log10().ceil());
    if hi > lo {
        (lo, hi)
    } else {
        (lo, lo * 10.0)
    }
}

/// Ticks of a log axis over whole decades: each decade, and 2 and 5 times it when the axis spans
/// three decades or fewer.
pub fn log_ticks(lo: f64, hi: f64) -> Vec<(f64, String)> {
    let (first, last) = (lo.log10().round() as i32, hi.log10().round() as i32);
    let fine = last - first <= 3;
    let mut out = Vec::new();
    for e in first..=last {
        let decade = 10f64.powi(e);
        for m in [1.0, 2.0, 5.0] {
            let v = m * decade;
            if (m == 1.0 || (fine && e < last)) && v <= hi * (1.0 + 1e-9) {
                out.push((v, log_label(v)));
            }
        }
    }
    out
}

fn log_label(v: f64) -> String {
    if (1e-3..1e6).contains(&v) {
        trim_number(v)
    } else {
        format!("{v:.0e}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_nice_numbers() {
        assert_eq!(tick_step(10.0, 8.0), 1.0);
        assert_eq!(tick_step(0.3, 6.0), 0.05);
        assert_eq!(tick_step(100.0, 8.0), 10.0);
    }

    #[test]
    fn ticks_fall_inside_the_range_on_nice_numbers() {
        let t = ticks(0.0, 0.3, 6.0);
        assert_eq!(t.len(), 7, "{t:?}");
        let labels: Vec<String> = t.iter().map(|&v| trim_number(v)).collect();
        assert_eq!(labels, ["0", "0.05", "0.1", "0.15", "0.2", "0.25", "0.3"]);
        assert_eq!(ticks(-0.02, 0.31, 6.0).first(), Some(&0.0));
        assert_eq!(ticks(1.0, 1.0, 6.0), vec![1.0]);
    }

    #[test]
    fn log_ticks_cover_the_decades() {
        assert_eq!(decades(0.35, 840.0), (0.1, 1000.0));
        assert_eq!(decades(10.0, 10.0), (10.0, 100.0));
        let labels: Vec<String> = log_ticks(0.1, 1000.0).into_iter().map(|t| t.1).collect();
        assert_eq!(labels, ["0.1", "1", "10", "100", "1000"]);
        let labels: Vec<String> = log_ticks(1.0, 100.0).into_iter().map(|t| t.1).collect();
        assert_eq!(labels, ["1", "2", "5", "10", "20", "50", "100"]);
    }

    #[test]
    fn tick_labels_switch_to_exponents_for_tiny_steps() {
        assert_eq!(tick_label(0.25, 0.05), "0.25");
        assert_eq!(tick_label(2e-6, 1e-6), "2.0e-6");
        assert_eq!(tick_label(0.0, 1e-6), "0");
    }

    #[test]
    fn a_long_legend_wraps_into_rows_and_shrinks_the_plot() {
        let entry = |t: &str| LegendEntry::new(Symbol::Bar { colour: PALETTE[0] }, t);
        let one = Frame::new((0.0, 1.0), (0.0, 1.0), false, vec![entry("a")]);
        let many = Frame::new(
            (0.0, 1.0),
            (0.0, 1.0),
            false,
            (0..12)
                .map(|i| entry(&format!("entry number {i}")))
                .collect(),
        );
        assert!(many.legend.len() > 1);
        assert!(many.x_axis() < one.x_axis());
        let mut svg = String::new();
        many.open(&mut svg, "t");
        many.close(&mut svg);
        assert_eq!(svg.matches("<rect").count(), 13);
        assert!(svg.trim_end().ends_with("</svg>"));
    }
}
