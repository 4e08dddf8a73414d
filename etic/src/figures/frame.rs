//! What every figure shares: nice tick values, tick labels, text escaping, and the frame of a
//! plot (SVG header, plot area, grid, axes, labels, legend, marks) that every figure draws on.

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
/// Text size of the column-sized figures, readable at 500 x 320 px.
pub const FONT_SIZE: f64 = 11.0;
/// Width of a character at `FONT_SIZE`, for laying out legends: DejaVu Sans, among the wider
/// faces, averages 5.3 px on our legends' text.
const CHAR_WIDTH: f64 = 5.6;
/// Height of a legend row at `FONT_SIZE`.
const LEGEND_ROW: f64 = 15.0;

/// Colours that stay apart from each other on screen and in print (matplotlib's tab10,
/// without its grey, kept for marks that are not data).
pub const PALETTE: [&str; 9] = [
    "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#bcbd22",
    "#17becf",
];
/// The colour of marks that are not data (impulse times, bounds).
pub const MARK: &str = "#555555";

/// The size of a figure, its margins and its text: the page a [`Frame`] is laid out on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Page {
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
    /// Size of tick labels and legend text [px]; every offset below the axis scales with it.
    pub font_size: f64,
    /// Size of the title [px].
    pub title_size: f64,
}

impl Page {
    /// Sized for a paper column: about 3.5 in wide at 144 dpi. Most figures.
    pub const COLUMN: Page = Page {
        width: 500.0,
        height: 320.0,
        left: 58.0,
        right: 14.0,
        top: 30.0,
        font_size: FONT_SIZE,
        title_size: 12.0,
    };
    /// The paper's figure (`etic simulate --plot`): wider, with larger text.
    pub const PAPER: Page = Page {
        width: 720.0,
        height: 420.0,
        left: 70.0,
        right: 20.0,
        top: 40.0,
        font_size: 13.0,
        title_size: 15.0,
    };

    /// How much larger than the column's text this page's is.
    fn scale(&self) -> f64 {
        self.font_size / FONT_SIZE
    }
}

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
    /// A short vertical segment (a jump, such as an impulse).
    Upright {
        /// Stroke colour.
        colour: &'static str,
    },
    /// A circle (a marker), outlined when `stroke` is set.
    Circle {
        /// Radius [px].
        radius: f64,
        /// Fill colour ("white" for a hollow marker).
        fill: &'static str,
        /// Outline colour, drawn 1.6 px wide.
        stroke: Option<&'static str>,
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

    fn width(&self, scale: f64) -> f64 {
        let symbol = if self.symbol == Symbol::None {
            0.0
        } else {
            24.0
        };
        symbol + text_width(&self.text, scale) + 14.0
    }
}

/// The estimated width of `text` at `scale` times `FONT_SIZE`.
fn text_width(text: &str, scale: f64) -> f64 {
    text.chars().count() as f64 * CHAR_WIDTH * scale
}

/// A labelled vertical line across the plot area: a bound or a nominal value on the x axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VerticalMark<'a> {
    /// Where, in data x.
    pub at: f64,
    /// Colour of the line and its label.
    pub colour: &'a str,
    /// Its dash array, e.g. "5 3".
    pub dash: &'a str,
    /// The label at its top.
    pub label: &'a str,
    /// The label's row from the top, so marks a few pixels apart keep their labels apart.
    pub row: usize,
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
    /// The text sizes of the page.
    font_size: f64,
    title_size: f64,
    /// The legend, laid out in rows.
    legend: Vec<Vec<LegendEntry>>,
}

impl Frame {
    /// A frame on a [`Page::COLUMN`] with its legend laid out in rows.
    pub fn new(
        x_range: (f64, f64),
        y_range: (f64, f64),
        y_log: bool,
        legend: Vec<LegendEntry>,
    ) -> Self {
        Self::on_page(Page::COLUMN, x_range, y_range, y_log, legend)
    }

    /// A frame on `page` with its legend laid out in rows.
    pub fn on_page(
        page: Page,
        x_range: (f64, f64),
        y_range: (f64, f64),
        y_log: bool,
        legend: Vec<LegendEntry>,
    ) -> Self {
        Self {
            width: page.width,
            height: page.height,
            left: page.left,
            right: page.right,
            top: page.top,
            x_range: widen(x_range),
            y_range: if y_log { y_range } else { widen(y_range) },
            y_log,
            font_size: page.font_size,
            title_size: page.title_size,
            legend: legend_rows(legend, page.width - 24.0, page.scale()),
        }
    }

    /// How much larger than the column's text this frame's is.
    fn scale(&self) -> f64 {
        self.font_size / FONT_SIZE
    }

    /// The bottom edge of the plot area: the x axis.
    pub fn x_axis(&self) -> f64 {
        // Tick labels, the axis label, then the legend rows.
        self.height - (40.0 + LEGEND_ROW * self.legend.len() as f64) * self.scale()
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
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" font-family="{FONT_FAMILY}" font-size="{}">"#,
            self.font_size
        );
        let _ = writeln!(svg, r#"<rect width="{w}" height="{h}" fill="white"/>"#);
        let _ = writeln!(
            svg,
            r#"<text x="{}" y="{}" text-anchor="middle" font-size="{}">{}</text>"#,
            w / 2.0,
            self.top * 3.0 / 5.0,
            self.title_size,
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
                bottom + 14.0 * self.scale(),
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
                y + 4.0 * self.scale(),
                xml_escape(label)
            );
        }
    }

    /// The two axes and their labels (each with its unit).
    pub fn axes(&self, svg: &mut String, x_label: &str, y_label: &str) {
        let (left, top, bottom, right) = (self.left, self.top, self.x_axis(), self.right_edge());
        let label_size = self.font_size + 1.0;
        let _ = writeln!(
            svg,
            r#"<g stroke="black" stroke-width="1"><line x1="{left}" y1="{bottom}" x2="{right}" y2="{bottom}"/><line x1="{left}" y1="{top}" x2="{left}" y2="{bottom}"/></g>"#
        );
        let _ = writeln!(
            svg,
            r#"<text x="{:.2}" y="{:.2}" text-anchor="middle" font-size="{label_size}">{}</text>"#,
            (left + right) / 2.0,
            bottom + 31.0 * self.scale(),
            xml_escape(x_label)
        );
        let _ = writeln!(
            svg,
            r#"<text transform="translate({:.2} {:.2}) rotate(-90)" text-anchor="middle" font-size="{label_size}">{}</text>"#,
            15.0 * self.scale(),
            (top + bottom) / 2.0,
            xml_escape(y_label)
        );
    }

    /// A curve through `points`, given in SVG coordinates (from `x` and `y`).
    pub fn polyline(
        &self,
        svg: &mut String,
        points: &[(f64, f64)],
        colour: &str,
        stroke_width: f64,
        dash: Option<&str>,
    ) {
        let points: Vec<String> = points
            .iter()
            .map(|(x, y)| format!("{x:.2},{y:.2}"))
            .collect();
        let _ = writeln!(
            svg,
            r#"<polyline points="{}" fill="none" stroke="{colour}" stroke-width="{stroke_width}"{}/>"#,
            points.join(" "),
            dash.map_or(String::new(), |d| format!(r#" stroke-dasharray="{d}""#))
        );
    }

    /// A dashed vertical line across the plot area with its label at the top, on the side away
    /// from the right edge so the label stays inside the plot.
    pub fn vertical_mark(&self, svg: &mut String, mark: &VerticalMark) {
        let x = self.x(mark.at);
        let room = text_width(mark.label, self.scale()) + 12.0;
        let (anchor, dx) = if x > self.right_edge() - room {
            ("end", -4.0)
        } else {
            ("start", 4.0)
        };
        let _ = writeln!(
            svg,
            r#"<line x1="{x:.2}" y1="{}" x2="{x:.2}" y2="{:.2}" stroke="{}" stroke-width="1.4" stroke-dasharray="{}"/><text x="{:.2}" y="{:.2}" text-anchor="{anchor}" fill="{}">{}</text>"#,
            self.top,
            self.x_axis(),
            mark.colour,
            mark.dash,
            x + dx,
            self.top + (11.0 + 13.0 * mark.row as f64) * self.scale(),
            mark.colour,
            xml_escape(mark.label)
        );
    }

    /// The legend rows under the axis label, then the end of the document.
    pub fn close(&self, svg: &mut String) {
        let scale = self.scale();
        for (i, row) in self.legend.iter().enumerate() {
            let y = self.x_axis() + (48.0 + LEGEND_ROW * i as f64) * scale;
            let mut x = 16.0;
            for entry in row {
                let text_x = match &entry.symbol {
                    Symbol::None => x,
                    symbol => {
                        let _ = writeln!(svg, "{}", symbol_svg(symbol, x, y - 4.0 * scale));
                        x + 24.0
                    }
                };
                let _ = writeln!(
                    svg,
                    r#"<text x="{text_x:.2}" y="{y:.2}">{}</text>"#,
                    xml_escape(&entry.text)
                );
                x += entry.width(scale);
            }
        }
        svg.push_str("</svg>\n");
    }
}

/// The entries in rows that fit in `room` px, in order.
fn legend_rows(legend: Vec<LegendEntry>, room: f64, scale: f64) -> Vec<Vec<LegendEntry>> {
    let mut rows: Vec<Vec<LegendEntry>> = Vec::new();
    let mut used = f64::INFINITY;
    for entry in legend {
        let w = entry.width(scale);
        if used + w > room {
            rows.push(Vec::new());
            used = 0.0;
        }
        used += w;
        if let Some(row) = rows.last_mut() {
            row.push(entry);
        }
    }
    rows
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
        Symbol::Upright { colour } => format!(
            r#"<line x1="{0:.2}" y1="{1:.2}" x2="{0:.2}" y2="{2:.2}" stroke="{colour}" stroke-width="1.6"/>"#,
            x + 9.0,
            y - 6.0,
            y + 6.0
        ),
        Symbol::Circle {
            radius,
            fill,
            stroke,
        } => format!(
            r#"<circle cx="{:.2}" cy="{y:.2}" r="{radius}" fill="{fill}"{}/>"#,
            x + 9.0,
            stroke.map_or(String::new(), |s| format!(
                r#" stroke="{s}" stroke-width="1.6""#
            ))
        ),
        Symbol::None => String::new(),
    }
}

/// Labelled ticks on whole numbers over `[0, top]`, for an axis of counts.
pub fn count_ticks(top: f64) -> Vec<(f64, String)> {
    linear_ticks(0.0, top, 5.0)
        .into_iter()
        .filter(|(v, _)| v.fract() == 0.0)
        .collect()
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
    // Past about 8 decades (a long run's state falls through 30), every few decades a tick, so
    // the labels do not overlap.
    let stride = ((last - first) as usize).div_ceil(8).max(1);
    let mut out = Vec::new();
    for e in (first..=last).step_by(stride) {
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

    #[test]
    fn the_paper_page_scales_its_text_and_the_offsets_under_the_axis() {
        let column = Frame::new((0.0, 1.0), (0.0, 1.0), false, vec![]);
        let paper = Frame::on_page(Page::PAPER, (0.0, 1.0), (0.0, 1.0), false, vec![]);
        assert_eq!(column.x_axis(), 280.0);
        assert!((paper.x_axis() - (420.0 - 40.0 * 13.0 / 11.0)).abs() < 1e-9);
        let mut svg = String::new();
        paper.open(&mut svg, "title");
        assert!(svg.contains(r#"width="720" height="420""#) && svg.contains(r#"font-size="13""#));
        assert!(svg.contains(r#"y="24" text-anchor="middle" font-size="15">title<"#));
    }

    #[test]
    fn a_vertical_mark_keeps_its_label_inside_the_plot() {
        let frame = Frame::new((0.0, 1.0), (0.0, 1.0), false, vec![]);
        let mark = |at| VerticalMark {
            at,
            colour: MARK,
            dash: "5 3",
            label: "tau_max (Theorem)",
            row: 1,
        };
        let mut svg = String::new();
        frame.vertical_mark(&mut svg, &mark(0.1));
        frame.vertical_mark(&mut svg, &mark(0.95));
        let anchors: Vec<&str> = svg
            .split("text-anchor=\"")
            .skip(1)
            .filter_map(|s| s.split('"').next())
            .collect();
        assert_eq!(anchors, ["start", "end"]);
        // The second row's label sits 13 px under the first row's place.
        assert_eq!(svg.matches(r#"y="54.00""#).count(), 2);
        assert_eq!(svg.matches(r#"stroke-dasharray="5 3""#).count(), 2);
    }

    #[test]
    fn markers_and_uprights_draw_in_the_legend() {
        let legend = vec![
            LegendEntry::new(
                Symbol::Circle {
                    radius: 4.0,
                    fill: "white",
                    stroke: Some(MARK),
                },
                "hollow",
            ),
            LegendEntry::new(Symbol::Upright { colour: MARK }, "jump"),
        ];
        let frame = Frame::new((0.0, 1.0), (0.0, 1.0), false, legend);
        let mut svg = String::new();
        frame.close(&mut svg);
        assert!(svg.contains(r##"r="4" fill="white" stroke="#555555" stroke-width="1.6"/>"##));
        // The upright is vertical: its two x are the same.
        let line = svg.split("<line ").nth(1).unwrap();
        let x1 = line
            .split("x1=\"")
            .nth(1)
            .unwrap()
            .split('"')
            .next()
            .unwrap();
        let x2 = line
            .split("x2=\"")
            .nth(1)
            .unwrap()
            .split('"')
            .next()
            .unwrap();
        assert_eq!(x1, x2);
        assert!(svg.contains(">hollow<") && svg.contains(">jump<"));
    }
}
