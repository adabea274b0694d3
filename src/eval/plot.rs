//! A small SVG plotter for reward-versus-cost figures (no font or system
//! library needed: the text is SVG text).

use std::fmt::Write;

/// One series: points with optional error bars and labels.
#[derive(Debug, Clone, Default)]
pub struct Series {
    pub name: String,
    /// CSS colour.
    pub color: String,
    /// (x, y, x error, y error, label).
    pub points: Vec<(f64, f64, f64, f64, String)>,
    /// Join the points with a line.
    pub line: bool,
    /// Draw markers.
    pub markers: bool,
}

/// A plot with axes, series and a legend.
#[derive(Debug, Clone, Default)]
pub struct SvgPlot {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub series: Vec<Series>,
}

const W: f64 = 720.0;
const H: f64 = 520.0;
const L: f64 = 70.0;
const R: f64 = 20.0;
const T: f64 = 40.0;
const B: f64 = 60.0;

fn esc(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

fn nice_range(lo: f64, hi: f64) -> (f64, f64) {
    if !(lo.is_finite() && hi.is_finite()) || hi - lo < 1e-9 {
        return (lo.min(0.0) - 0.5, hi.max(0.0) + 0.5);
    }
    let pad = (hi - lo) * 0.05;
    (lo - pad, hi + pad)
}

impl SvgPlot {
    /// Renders the plot as an SVG document.
    pub fn render(&self) -> String {
        let pts = self.series.iter().flat_map(|s| s.points.iter());
        let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
        for (x, y, ex, ey, _) in pts {
            x0 = x0.min(x - ex);
            x1 = x1.max(x + ex);
            y0 = y0.min(y - ey);
            y1 = y1.max(y + ey);
        }
        let (x0, x1) = nice_range(x0, x1);
        let (y0, y1) = nice_range(y0, y1);
        let sx = |x: f64| L + (x - x0) / (x1 - x0) * (W - L - R);
        let sy = |y: f64| H - B - (y - y0) / (y1 - y0) * (H - T - B);
        let mut s = String::new();
        let _ = writeln!(
            s,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" viewBox="0 0 {W} {H}" font-family="sans-serif" font-size="12">"#
        );
        let _ = writeln!(s, r#"<rect width="{W}" height="{H}" fill="white"/>"#);
        let _ = writeln!(
            s,
            r#"<text x="{}" y="24" text-anchor="middle" font-size="15">{}</text>"#,
            W / 2.0,
            esc(&self.title)
        );
        // Axes and ticks.
        let _ = writeln!(
            s,
            r#"<rect x="{L}" y="{T}" width="{}" height="{}" fill="none" stroke="black"/>"#,
            W - L - R,
            H - T - B
        );
        for i in 0..=5 {
            let fx = x0 + (x1 - x0) * i as f64 / 5.0;
            let fy = y0 + (y1 - y0) * i as f64 / 5.0;
            let _ = writeln!(
                s,
                r##"<line x1="{0:.1}" y1="{1}" x2="{0:.1}" y2="{2}" stroke="#ddd"/><text x="{0:.1}" y="{3}" text-anchor="middle">{4:.2}</text>"##,
                sx(fx),
                T,
                H - B,
                H - B + 16.0,
                fx
            );
            let _ = writeln!(
                s,
                r##"<line x1="{1}" y1="{0:.1}" x2="{2}" y2="{0:.1}" stroke="#ddd"/><text x="{3}" y="{4:.1}" text-anchor="end">{5:.2}</text>"##,
                sy(fy),
                L,
                W - R,
                L - 6.0,
                sy(fy) + 4.0,
                fy
            );
        }
        let _ = writeln!(
            s,
            r#"<text x="{}" y="{}" text-anchor="middle">{}</text>"#,
            (L + W - R) / 2.0,
            H - 20.0,
            esc(&self.x_label)
        );
        let _ = writeln!(
            s,
            r#"<text x="18" y="{0}" text-anchor="middle" transform="rotate(-90 18 {0})">{1}</text>"#,
            (T + H - B) / 2.0,
            esc(&self.y_label)
        );
        for (i, series) in self.series.iter().enumerate() {
            let c = &series.color;
            if series.line && series.points.len() > 1 {
                let path: Vec<String> = series
                    .points
                    .iter()
                    .map(|p| format!("{:.1},{:.1}", sx(p.0), sy(p.1)))
                    .collect();
                let _ = writeln!(
                    s,
                    r#"<polyline points="{}" fill="none" stroke="{c}" stroke-width="2"/>"#,
                    path.join(" ")
                );
            }
            for (x, y, ex, ey, label) in &series.points {
                if *ex > 0.0 {
                    let _ = writeln!(
                        s,
                        r#"<line x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="{c}" stroke-opacity="0.35"/>"#,
                        sx(x - ex),
                        sy(*y),
                        sx(x + ex),
                        sy(*y)
                    );
                }
                if *ey > 0.0 {
                    let _ = writeln!(
                        s,
                        r#"<line x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="{c}" stroke-opacity="0.35"/>"#,
                        sx(*x),
                        sy(y - ey),
                        sx(*x),
                        sy(y + ey)
                    );
                }
                if series.markers {
                    let _ = writeln!(
                        s,
                        r#"<circle cx="{:.1}" cy="{:.1}" r="3.5" fill="{c}"/>"#,
                        sx(*x),
                        sy(*y)
                    );
                }
                if !label.is_empty() {
                    let _ = writeln!(
                        s,
                        r#"<text x="{:.1}" y="{:.1}" fill="{c}" font-size="10">{}</text>"#,
                        sx(*x) + 5.0,
                        sy(*y) - 5.0,
                        esc(label)
                    );
                }
            }
            let ly = T + 16.0 + 18.0 * i as f64;
            let _ = writeln!(
                s,
                r#"<rect x="{:.1}" y="{:.1}" width="12" height="12" fill="{c}"/><text x="{:.1}" y="{:.1}">{}</text>"#,
                L + 12.0,
                ly - 10.0,
                L + 30.0,
                ly,
                esc(&series.name)
            );
        }
        s.push_str("</svg>\n");
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn renders_series_points_and_escaped_labels() {
        let plot = SvgPlot {
            title: "reward <vs> cost".into(),
            x_label: "cost".into(),
            y_label: "reward".into(),
            series: vec![Series {
                name: "BFTQ".into(),
                color: "blue".into(),
                points: vec![(0.0, 0.0, 0.1, 0.1, "β=0".into()), (0.5, 0.8, 0.0, 0.0, "β=0.5".into())],
                line: true,
                markers: true,
            }],
        };
        let svg = plot.render();
        assert!(svg.starts_with("<svg") && svg.ends_with("</svg>\n"));
        assert_eq!(svg.matches("<circle").count(), 2);
        assert!(svg.contains("reward &lt;vs&gt; cost"));
        assert!(svg.contains("β=0.5") && svg.contains("<polyline"));
    }
}
