//! Line charts as standalone SVG: mean lines with a shaded band (spread over seeds),
//! an optional shaded x-range (the allowed voltage band) and a legend.
//!
//! Each series is one `<g class="series" data-name="...">` holding a `path.band` (if
//! any) and a `path.line`, so that a test or a script can find the series by name.

use std::fmt::Write as _;

/// One curve: its points, an optional band (x, low, high) and a colour.
#[derive(Clone, Debug, Default)]
pub struct Series {
    pub name: String,
    pub points: Vec<(f64, f64)>,
    pub band: Vec<(f64, f64, f64)>,
    pub color: String,
    pub dashed: bool,
}

/// One panel: axes, labels with units, curves.
#[derive(Clone, Debug, Default)]
pub struct Chart {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub series: Vec<Series>,
    /// A shaded x-range with its caption, e.g. the allowed voltage band.
    pub x_shade: Option<(f64, f64, String)>,
    /// A vertical marker line with its caption, e.g. S_max.
    pub x_marker: Option<(f64, String)>,
}

/// A palette that stays readable in print and for colour-blind readers (Okabe–Ito).
pub const PALETTE: [&str; 8] = [
    "#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#000000", "#F0E442",
];

const PANEL_W: f64 = 720.0;
const PANEL_H: f64 = 300.0;
const MARGIN_L: f64 = 80.0;
const MARGIN_R: f64 = 180.0;
const MARGIN_T: f64 = 36.0;
const MARGIN_B: f64 = 52.0;

/// Renders the panels stacked vertically in one SVG document.
pub fn render(panels: &[Chart]) -> String {
    let height = PANEL_H * panels.len().max(1) as f64;
    let mut out = String::new();
    let _ = writeln!(
        out,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{PANEL_W}" height="{height}" viewBox="0 0 {PANEL_W} {height}" font-family="sans-serif" font-size="12">"#
    );
    let _ = writeln!(out, r#"<rect width="100%" height="100%" fill="white"/>"#);
    for (k, chart) in panels.iter().enumerate() {
        render_panel(&mut out, chart, k as f64 * PANEL_H);
    }
    out.push_str("</svg>\n");
    out
}

struct Frame {
    x0: f64,
    x1: f64,
    y0: f64,
    y1: f64,
    top: f64,
}

impl Frame {
    fn px(&self, x: f64) -> f64 {
        let w = PANEL_W - MARGIN_L - MARGIN_R;
        MARGIN_L + (x - self.x0) / (self.x1 - self.x0) * w
    }
    fn py(&self, y: f64) -> f64 {
        let h = PANEL_H - MARGIN_T - MARGIN_B;
        self.top + MARGIN_T + h - (y - self.y0) / (self.y1 - self.y0) * h
    }
}

fn render_panel(out: &mut String, chart: &Chart, top: f64) {
    let (xr, yr) = data_range(chart);
    let (x0, x1, xstep) = nice_axis(xr.0, xr.1);
    let (y0, y1, ystep) = nice_axis(yr.0, yr.1);
    let f = Frame {
        x0,
        x1,
        y0,
        y1,
        top,
    };
    let plot_bottom = f.py(y0);
    let plot_top = f.py(y1);

    let _ = writeln!(
        out,
        r#"<text x="{:.1}" y="{:.1}" font-size="14" font-weight="bold">{}</text>"#,
        MARGIN_L,
        top + 22.0,
        esc(&chart.title)
    );
    if let Some((a, b, caption)) = &chart.x_shade {
        let (pa, pb) = (f.px(a.max(x0)), f.px(b.min(x1)));
        if pb > pa {
            let _ = writeln!(
                out,
                r##"<rect class="shade" x="{pa:.1}" y="{plot_top:.1}" width="{:.1}" height="{:.1}" fill="#2ca02c" fill-opacity="0.10"><title>{}</title></rect>"##,
                pb - pa,
                plot_bottom - plot_top,
                esc(caption)
            );
        }
    }
    // Grid and ticks.
    for k in 0..=((x1 - x0) / xstep).round() as i64 {
        let x = x0 + k as f64 * xstep;
        let p = f.px(x);
        let _ = writeln!(
            out,
            r##"<line x1="{p:.1}" y1="{plot_top:.1}" x2="{p:.1}" y2="{plot_bottom:.1}" stroke="#e0e0e0"/><text x="{p:.1}" y="{:.1}" text-anchor="middle">{}</text>"##,
            plot_bottom + 16.0,
            tick_label(x, xstep)
        );
    }
    for k in 0..=((y1 - y0) / ystep).round() as i64 {
        let y = y0 + k as f64 * ystep;
        let p = f.py(y);
        let _ = writeln!(
            out,
            r##"<line x1="{MARGIN_L:.1}" y1="{p:.1}" x2="{:.1}" y2="{p:.1}" stroke="#e0e0e0"/><text x="{:.1}" y="{:.1}" text-anchor="end">{}</text>"##,
            PANEL_W - MARGIN_R,
            MARGIN_L - 6.0,
            p + 4.0,
            tick_label(y, ystep)
        );
    }
    let _ = writeln!(
        out,
        r##"<rect x="{MARGIN_L:.1}" y="{plot_top:.1}" width="{:.1}" height="{:.1}" fill="none" stroke="#333"/>"##,
        PANEL_W - MARGIN_L - MARGIN_R,
        plot_bottom - plot_top
    );
    let _ = writeln!(
        out,
        r#"<text class="x-label" x="{:.1}" y="{:.1}" text-anchor="middle">{}</text>"#,
        (MARGIN_L + PANEL_W - MARGIN_R) / 2.0,
        plot_bottom + 36.0,
        esc(&chart.x_label)
    );
    let _ = writeln!(
        out,
        r#"<text class="y-label" transform="translate({:.1},{:.1}) rotate(-90)" text-anchor="middle">{}</text>"#,
        18.0,
        (plot_top + plot_bottom) / 2.0,
        esc(&chart.y_label)
    );
    if let Some((x, caption)) = &chart.x_marker {
        let p = f.px(*x);
        let _ = writeln!(
            out,
            r##"<line class="marker" x1="{p:.1}" y1="{plot_top:.1}" x2="{p:.1}" y2="{plot_bottom:.1}" stroke="#555" stroke-dasharray="2,3"><title>{}</title></line>"##,
            esc(caption)
        );
    }
    for (k, s) in chart.series.iter().enumerate() {
        let color = if s.color.is_empty() {
            PALETTE[k % PALETTE.len()]
        } else {
            s.color.as_str()
        };
        let _ = writeln!(out, r#"<g class="series" data-name="{}">"#, esc(&s.name));
        if !s.band.is_empty() {
            let mut d = String::new();
            for (j, (x, _, hi)) in s.band.iter().enumerate() {
                let _ = write!(
                    d,
                    "{}{:.2},{:.2} ",
                    if j == 0 { "M" } else { "L" },
                    f.px(*x),
                    f.py(*hi)
                );
            }
            for (x, lo, _) in s.band.iter().rev() {
                let _ = write!(d, "L{:.2},{:.2} ", f.px(*x), f.py(*lo));
            }
            d.push('Z');
            let _ = writeln!(
                out,
                r#"<path class="band" d="{d}" fill="{color}" fill-opacity="0.18" stroke="none"/>"#
            );
        }
        let mut d = String::new();
        for (j, (x, y)) in s.points.iter().enumerate() {
            let _ = write!(
                d,
                "{}{:.2},{:.2} ",
                if j == 0 { "M" } else { "L" },
                f.px(*x),
                f.py(*y)
            );
        }
        let dash = if s.dashed {
            r#" stroke-dasharray="6,4""#
        } else {
            ""
        };
        let _ = writeln!(
            out,
            r#"<path class="line" d="{}" fill="none" stroke="{color}" stroke-width="1.8"{dash}/>"#,
            d.trim_end()
        );
        // Legend entry.
        let ly = top + MARGIN_T + 8.0 + 18.0 * k as f64;
        let lx = PANEL_W - MARGIN_R + 12.0;
        let _ = writeln!(
            out,
            r#"<line x1="{lx:.1}" y1="{ly:.1}" x2="{:.1}" y2="{ly:.1}" stroke="{color}" stroke-width="3"{dash}/><text x="{:.1}" y="{:.1}">{}</text>"#,
            lx + 22.0,
            lx + 28.0,
            ly + 4.0,
            esc(&s.name)
        );
        out.push_str("</g>\n");
    }
}

fn data_range(chart: &Chart) -> ((f64, f64), (f64, f64)) {
    let mut xs = (f64::INFINITY, f64::NEG_INFINITY);
    let mut ys = (f64::INFINITY, f64::NEG_INFINITY);
    let mut take = |x: f64, y: f64| {
        if x.is_finite() && y.is_finite() {
            xs = (xs.0.min(x), xs.1.max(x));
            ys = (ys.0.min(y), ys.1.max(y));
        }
    };
    for s in &chart.series {
        s.points.iter().for_each(|&(x, y)| take(x, y));
        for &(x, lo, hi) in &s.band {
            take(x, lo);
            take(x, hi);
        }
    }
    if let Some((a, b, _)) = chart.x_shade {
        xs = (xs.0.min(a), xs.1.max(b));
    }
    if !xs.0.is_finite() {
        return ((0.0, 1.0), (0.0, 1.0));
    }
    (xs, ys)
}

/// Axis bounds and a tick step of 1, 2 or 5 × 10^k with about five ticks.
pub fn nice_axis(lo: f64, hi: f64) -> (f64, f64, f64) {
    let (lo, hi) = if hi - lo > 1e-12 * hi.abs().max(1.0) {
        (lo, hi)
    } else {
        (lo - 0.5 * lo.abs().max(1.0), hi + 0.5 * hi.abs().max(1.0))
    };
    let raw = (hi - lo) / 5.0;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * mag);
    ((lo / step).floor() * step, (hi / step).ceil() * step, step)
}

fn tick_label(v: f64, step: f64) -> String {
    let decimals = (-step.log10().floor()).max(0.0) as usize;
    if v.abs() >= 1e5 || (v != 0.0 && v.abs() < 1e-3 && decimals > 4) {
        format!("{v:.1e}")
    } else {
        format!("{v:.decimals$}")
    }
}

/// XML text escaping.
pub fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nice_axis_covers_data_with_round_steps() {
        let (lo, hi, step) = nice_axis(0.93, 1.07);
        assert!(lo <= 0.93 && hi >= 1.07);
        assert!((step - 0.05).abs() < 1e-12, "step {step}");
        let (lo, hi, step) = nice_axis(3.0, 3.0);
        assert!(lo < 3.0 && hi > 3.0 && step > 0.0);
    }

    #[test]
    fn series_are_named_groups_with_line_and_band() {
        let chart = Chart {
            title: "cost <k>".into(),
            x_label: "episode".into(),
            y_label: "cost (k)".into(),
            series: vec![Series {
                name: "Init. & co".into(),
                points: vec![(0.0, 1.0), (1.0, 2.0)],
                band: vec![(0.0, 0.5, 1.5), (1.0, 1.5, 2.5)],
                ..Default::default()
            }],
            ..Default::default()
        };
        let svg = render(&[chart]);
        assert!(svg.contains(r#"data-name="Init. &amp; co""#));
        assert!(svg.contains(r#"class="band""#));
        assert!(svg.contains(r#"class="line""#));
        assert!(svg.contains("cost &lt;k&gt;"));
        assert!(!svg.contains("NaN"));
    }
}
