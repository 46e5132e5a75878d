//! Small SVG plots for reports: line charts (silhouette, hit ratio against the number of zones) and
//! a top view of a localization run (map positions, truth, estimates, errors).
//!
//! Written by hand: plotters draws text only through system font libraries (font-kit and
//! fontconfig), which a bare machine does not have; an SVG document names its font and lets the
//! viewer render it, in a few lines.

use crate::cold::Pose2;

const W: f64 = 640.0;
const H: f64 = 400.0;
const MARGIN: f64 = 56.0;

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

struct Frame {
    x0: f64,
    x1: f64,
    y0: f64,
    y1: f64,
    /// Extra room on the right (for a legend).
    right: f64,
}

impl Frame {
    fn fit(points: impl Iterator<Item = (f64, f64)>) -> Self {
        let (mut x0, mut x1, mut y0, mut y1) = (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        );
        for (x, y) in points.filter(|(x, y)| x.is_finite() && y.is_finite()) {
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
        if !x0.is_finite() {
            return Self {
                x0: 0.0,
                x1: 1.0,
                y0: 0.0,
                y1: 1.0,
                right: 0.0,
            };
        }
        let pad = |a: f64, b: f64| {
            if (b - a).abs() < 1e-9 {
                (a - 0.5, b + 0.5)
            } else {
                (a, b)
            }
        };
        let (x0, x1) = pad(x0, x1);
        let (y0, y1) = pad(y0, y1);
        Self {
            x0,
            x1,
            y0,
            y1,
            right: 0.0,
        }
    }
    fn px(&self, x: f64) -> f64 {
        MARGIN + (x - self.x0) / (self.x1 - self.x0) * (W - 2.0 * MARGIN - self.right)
    }
    fn py(&self, y: f64) -> f64 {
        H - MARGIN - (y - self.y0) / (self.y1 - self.y0) * (H - 2.0 * MARGIN)
    }
    fn axes(&self, title: &str, x_label: &str, y_label: &str) -> String {
        let mut s = format!(
            "<text x='{}' y='24' font-size='16' text-anchor='middle'>{}</text>\n<rect x='{MARGIN}' y='{MARGIN}' width='{}' height='{}' fill='none' stroke='#888'/>\n",
            W / 2.0,
            escape(title),
            W - 2.0 * MARGIN - self.right,
            H - 2.0 * MARGIN
        );
        for i in 0..=4 {
            let fx = self.x0 + (self.x1 - self.x0) * f64::from(i) / 4.0;
            let fy = self.y0 + (self.y1 - self.y0) * f64::from(i) / 4.0;
            s += &format!(
                "<text x='{:.1}' y='{:.1}' font-size='11' text-anchor='middle'>{}</text>\n<text x='{:.1}' y='{:.1}' font-size='11' text-anchor='end'>{}</text>\n",
                self.px(fx),
                H - MARGIN + 16.0,
                tick(fx),
                MARGIN - 6.0,
                self.py(fy) + 4.0,
                tick(fy)
            );
        }
        s += &format!(
            "<text x='{}' y='{}' font-size='12' text-anchor='middle'>{}</text>\n<text x='14' y='{}' font-size='12' text-anchor='middle' transform='rotate(-90 14 {})'>{}</text>\n",
            (W - self.right) / 2.0,
            H - 14.0,
            escape(x_label),
            H / 2.0,
            H / 2.0,
            escape(y_label)
        );
        s
    }
}

fn tick(v: f64) -> String {
    if v.abs() >= 100.0 || (v - v.round()).abs() < 1e-9 {
        format!("{v:.0}")
    } else {
        format!("{v:.2}")
    }
}

const COLOURS: [&str; 8] = [
    "#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf",
];

fn document(body: String) -> String {
    format!(
        "<svg xmlns='http://www.w3.org/2000/svg' width='{W}' height='{H}' viewBox='0 0 {W} {H}' font-family='sans-serif'>\n<rect width='100%' height='100%' fill='white'/>\n{body}</svg>\n"
    )
}

/// A line chart of named series of (x, y) points.
pub fn line_chart(
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[(String, Vec<(f64, f64)>)],
) -> String {
    let mut frame = Frame::fit(series.iter().flat_map(|s| s.1.iter().copied()));
    frame.right = 110.0;
    let mut body = frame.axes(title, x_label, y_label);
    for (i, (name, points)) in series.iter().enumerate() {
        let colour = COLOURS[i % COLOURS.len()];
        let path: Vec<String> = points
            .iter()
            .filter(|(x, y)| x.is_finite() && y.is_finite())
            .map(|(x, y)| format!("{:.1},{:.1}", frame.px(*x), frame.py(*y)))
            .collect();
        body += &format!(
            "<polyline fill='none' stroke='{colour}' stroke-width='2' points='{}'/>\n",
            path.join(" ")
        );
        for p in &path {
            let (x, y) = p.split_once(',').unwrap_or(("0", "0"));
            body += &format!("<circle cx='{x}' cy='{y}' r='3' fill='{colour}'/>\n");
        }
        body += &format!(
            "<text x='{:.1}' y='{:.1}' font-size='12' fill='{colour}'>{}</text>\n",
            W - MARGIN - frame.right + 8.0,
            MARGIN + 16.0 + 16.0 * i as f64,
            escape(name)
        );
    }
    document(body)
}

/// Top view of a run: map positions (grey), each estimate (red) joined to its truth (blue).
pub fn run_view(title: &str, map: &[Pose2], pairs: &[(Pose2, Pose2)]) -> String {
    let all = map.iter().chain(pairs.iter().flat_map(|(t, e)| [t, e]));
    let fitted = Frame::fit(all.map(|p| (p.x, p.y)));
    // Same scale on both axes, so rooms keep their shape.
    let span = ((fitted.x1 - fitted.x0) / (W - 2.0 * MARGIN))
        .max((fitted.y1 - fitted.y0) / (H - 2.0 * MARGIN));
    let (cx, cy) = ((fitted.x0 + fitted.x1) / 2.0, (fitted.y0 + fitted.y1) / 2.0);
    let (hw, hh) = (
        span * (W - 2.0 * MARGIN) / 2.0,
        span * (H - 2.0 * MARGIN) / 2.0,
    );
    let frame = Frame {
        x0: cx - hw,
        x1: cx + hw,
        y0: cy - hh,
        y1: cy + hh,
        right: 0.0,
    };
    let mut body = frame.axes(title, "x (m)", "y (m)");
    for p in map {
        body += &format!(
            "<circle cx='{:.1}' cy='{:.1}' r='2' fill='#bbb'/>\n",
            frame.px(p.x),
            frame.py(p.y)
        );
    }
    for (t, e) in pairs {
        body += &format!(
            "<line x1='{:.1}' y1='{:.1}' x2='{:.1}' y2='{:.1}' stroke='#d62728' stroke-opacity='0.5'/>\n<circle cx='{:.1}' cy='{:.1}' r='2.5' fill='#1f77b4'/>\n<circle cx='{:.1}' cy='{:.1}' r='2.5' fill='#d62728'/>\n",
            frame.px(t.x),
            frame.py(t.y),
            frame.px(e.x),
            frame.py(e.y),
            frame.px(t.x),
            frame.py(t.y),
            frame.px(e.x),
            frame.py(e.y)
        );
    }
    body += &format!(
        "<text x='{MARGIN}' y='{}' font-size='12'><tspan fill='#888'>map images</tspan>  <tspan fill='#1f77b4'>truth</tspan>  <tspan fill='#d62728'>estimate (line: error)</tspan></text>\n",
        MARGIN - 8.0
    );
    document(body)
}
