//! Plain SVG charts for the report: line charts over time with shaded bands, and path views
//! with equal scales on both axes (a top view whose circles look like circles).

use std::fmt::Write as _;

/// One polyline and its CSS class (`you`, `expert`, ...).
#[derive(Debug, Clone)]
pub struct Line {
    /// Points in data units.
    pub points: Vec<(f64, f64)>,
    /// CSS class.
    pub class: &'static str,
}

/// A chart.
#[derive(Debug, Clone)]
pub struct Chart {
    /// `id` of the `<svg>` (for tests and links).
    pub id: String,
    /// Size in CSS pixels (the SVG scales to its container).
    pub width: f64,
    /// Height in CSS pixels.
    pub height: f64,
    /// Axis titles.
    pub x_label: String,
    /// Axis titles.
    pub y_label: String,
    /// The lines, drawn in order.
    pub lines: Vec<Line>,
    /// Shaded x ranges (idle periods).
    pub bands: Vec<(f64, f64)>,
    /// Equal data units per pixel on both axes.
    pub equal_scale: bool,
    /// Whether y starts at 0 (speeds).
    pub y_from_zero: bool,
    /// Points marked with a dot, with their class.
    pub dots: Vec<((f64, f64), &'static str)>,
    /// Ticks on x at whole numbers only (session counts).
    pub x_integer: bool,
}

const LEFT: f64 = 58.0;
const RIGHT: f64 = 12.0;
const TOP: f64 = 10.0;
const BOTTOM: f64 = 38.0;

/// The round step (1, 2 or 5 × 10ⁿ) that puts about `count` ticks on `[lo, hi]`; at
/// least `min_step`.
fn tick_step(lo: f64, hi: f64, count: usize, min_step: f64) -> f64 {
    if hi <= lo || !lo.is_finite() || !hi.is_finite() {
        return min_step.max(1e-12);
    }
    let raw = ((hi - lo) / count.max(1) as f64).max(min_step);
    let magnitude = 10f64.powf(raw.log10().floor());
    [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * magnitude)
        .find(|s| *s >= raw * (1.0 - 1e-9))
        .unwrap_or(10.0 * magnitude)
}

/// Tick values, multiples of `step` within `[lo, hi]`.
fn ticks_with(lo: f64, hi: f64, step: f64) -> Vec<f64> {
    if hi < lo || !lo.is_finite() || !hi.is_finite() {
        return vec![lo];
    }
    let magnitude = 10f64.powf(step.log10().floor());
    let first = (lo / step).ceil() as i64;
    let last = (hi / step).floor() as i64;
    // Rounded, so that 3 × 0.2 is 0.6 and not 0.6000000000000001.
    (first..=last)
        .map(|k| {
            let units = (k as f64 * step / magnitude).round();
            if magnitude < 1.0 {
                units / (1.0 / magnitude).round()
            } else {
                units * magnitude
            }
        })
        .collect()
}

/// About `count` round tick values covering `[lo, hi]`.
pub fn ticks(lo: f64, hi: f64, count: usize) -> Vec<f64> {
    ticks_with(lo, hi, tick_step(lo, hi, count, 0.0))
}

fn tick_label(v: f64, step: f64) -> String {
    let decimals = if step >= 1.0 {
        0
    } else {
        (-step.log10().floor()) as usize
    };
    format!("{v:.decimals$}").replace('-', "−")
}

fn range(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    values
        .filter(|v| v.is_finite())
        .fold(None, |acc, v| match acc {
            None => Some((v, v)),
            Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
        })
}

/// Renders `chart` as an inline `<svg>` element.
pub fn render(chart: &Chart) -> String {
    let all = || chart.lines.iter().flat_map(|l| l.points.iter());
    let (mut x0, mut x1) = range(all().map(|p| p.0)).unwrap_or((0.0, 1.0));
    let (mut y0, mut y1) = range(all().map(|p| p.1)).unwrap_or((0.0, 1.0));
    if chart.y_from_zero {
        y0 = y0.min(0.0);
    }
    let pad = |lo: &mut f64, hi: &mut f64, fraction: f64| {
        let span = (*hi - *lo).max(1e-9);
        *lo -= span * fraction;
        *hi += span * fraction;
    };
    if chart.equal_scale {
        pad(&mut x0, &mut x1, 0.05);
        pad(&mut y0, &mut y1, 0.05);
    } else if !chart.y_from_zero {
        pad(&mut y0, &mut y1, 0.05);
    } else {
        y1 += (y1 - y0).max(1e-9) * 0.05;
    }
    let (pw, ph) = (chart.width - LEFT - RIGHT, chart.height - TOP - BOTTOM);
    if chart.equal_scale {
        // Widen the narrower range so that a data unit is as long on both axes.
        let per_px = ((x1 - x0) / pw).max((y1 - y0) / ph);
        let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
        (x0, x1) = (cx - 0.5 * per_px * pw, cx + 0.5 * per_px * pw);
        (y0, y1) = (cy - 0.5 * per_px * ph, cy + 0.5 * per_px * ph);
    }
    let sx = |x: f64| LEFT + (x - x0) / (x1 - x0) * pw;
    let sy = |y: f64| TOP + (1.0 - (y - y0) / (y1 - y0)) * ph;
    let mut s = String::new();
    let _ = write!(
        s,
        r#"<svg id="{}" class="chart" viewBox="0 0 {} {}" width="{}" height="{}" role="img" xmlns="http://www.w3.org/2000/svg">"#,
        chart.id, chart.width, chart.height, chart.width, chart.height
    );
    for &(a, b) in &chart.bands {
        let (a, b) = (sx(a.max(x0)), sx(b.min(x1)));
        if b > a {
            let _ = write!(
                s,
                r#"<rect class="idle" x="{a:.1}" y="{TOP}" width="{:.1}" height="{ph:.1}"/>"#,
                b - a
            );
        }
    }
    let xs = tick_step(
        x0,
        x1,
        ((pw / 70.0) as usize).max(2),
        if chart.x_integer { 1.0 } else { 0.0 },
    );
    let ys = tick_step(y0, y1, ((ph / 30.0) as usize).max(4), 0.0);
    let (xt, yt) = (ticks_with(x0, x1, xs), ticks_with(y0, y1, ys));
    for &t in &xt {
        let x = sx(t);
        let _ = write!(
            s,
            r#"<line class="grid" x1="{x:.1}" y1="{TOP}" x2="{x:.1}" y2="{:.1}"/><text class="tick" x="{x:.1}" y="{:.1}" text-anchor="middle">{}</text>"#,
            TOP + ph,
            TOP + ph + 14.0,
            tick_label(t, xs)
        );
    }
    for &t in &yt {
        let y = sy(t);
        let _ = write!(
            s,
            r#"<line class="grid" x1="{LEFT}" y1="{y:.1}" x2="{:.1}" y2="{y:.1}"/><text class="tick" x="{:.1}" y="{:.1}" text-anchor="end">{}</text>"#,
            LEFT + pw,
            LEFT - 5.0,
            y + 3.5,
            tick_label(t, ys)
        );
    }
    let _ = write!(
        s,
        r#"<rect class="frame" x="{LEFT}" y="{TOP}" width="{pw:.1}" height="{ph:.1}"/>"#
    );
    for line in &chart.lines {
        let mut d = String::with_capacity(line.points.len() * 14);
        let mut pen_down = false;
        for &(x, y) in &line.points {
            if !(x.is_finite() && y.is_finite()) {
                pen_down = false;
                continue;
            }
            let _ = write!(
                d,
                "{}{:.1} {:.1}",
                if pen_down { " L" } else { " M" },
                sx(x),
                sy(y)
            );
            pen_down = true;
        }
        let _ = write!(
            s,
            r#"<path class="{}" d="{}"/>"#,
            line.class,
            d.trim_start()
        );
    }
    for &((x, y), class) in &chart.dots {
        if x.is_finite() && y.is_finite() {
            let _ = write!(
                s,
                r#"<circle class="{class}" cx="{:.1}" cy="{:.1}" r="3"/>"#,
                sx(x),
                sy(y)
            );
        }
    }
    let _ = write!(
        s,
        r#"<text class="axis" x="{:.1}" y="{:.1}" text-anchor="middle">{}</text><text class="axis" transform="translate(13 {:.1}) rotate(-90)" text-anchor="middle">{}</text></svg>"#,
        LEFT + 0.5 * pw,
        chart.height - 6.0,
        super::escape(&chart.x_label),
        TOP + 0.5 * ph,
        super::escape(&chart.y_label)
    );
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_ticks() {
        assert_eq!(ticks(0.0, 10.0, 5), vec![0.0, 2.0, 4.0, 6.0, 8.0, 10.0]);
        assert_eq!(ticks(0.13, 0.61, 4), vec![0.2, 0.4, 0.6]);
        assert_eq!(ticks(-3.0, 31.0, 4), vec![0.0, 10.0, 20.0, 30.0]);
        assert_eq!(ticks(1.0, 1.0, 4), vec![1.0]);
        // One tick in range still gets a label with the step's decimals.
        assert_eq!(tick_label(0.4, tick_step(0.29, 0.52, 2, 0.0)), "0.4");
        assert_eq!(
            ticks_with(0.8, 3.2, tick_step(0.8, 3.2, 5, 1.0)),
            vec![1.0, 2.0, 3.0]
        );
    }

    #[test]
    fn a_chart_has_its_lines_bands_and_labels() {
        let svg = render(&Chart {
            id: "c".into(),
            width: 400.0,
            height: 200.0,
            x_label: "time (s)".into(),
            y_label: "speed <mm/s>".into(),
            lines: vec![Line {
                points: vec![(0.0, 0.0), (1.0, 2.0), (f64::NAN, 1.0), (2.0, 1.0)],
                class: "you",
            }],
            bands: vec![(0.5, 0.8)],
            equal_scale: false,
            y_from_zero: true,
            dots: Vec::new(),
            x_integer: false,
        });
        assert!(svg.starts_with("<svg id=\"c\""));
        assert_eq!(svg.matches("<rect class=\"idle\"").count(), 1);
        // A non-finite point lifts the pen: two sub-paths.
        let d = svg.split("class=\"you\" d=\"").nth(1).unwrap();
        assert_eq!(d.split('"').next().unwrap().matches('M').count(), 2);
        assert!(svg.contains("speed &lt;mm/s&gt;"));
    }
}
