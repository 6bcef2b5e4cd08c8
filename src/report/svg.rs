//! Small, dependency-free SVG line charts for the HTML report.

use std::fmt::Write;

pub struct Line<'a> {
    pub label: &'a str,
    pub color: &'a str,
    pub points: Vec<(f64, f64)>,
    /// Optional band (x, low, high) drawn under the line, e.g. mean ± SD.
    pub band: Option<Vec<(f64, f64, f64)>>,
}

/// A "nice" tick step for a span, 1, 2 or 5 times a power of ten.
fn tick_step(span: f64, target: usize) -> f64 {
    let raw = span / target.max(1) as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let norm = raw / mag;
    let nice = if norm < 1.5 {
        1.0
    } else if norm < 3.5 {
        2.0
    } else if norm < 7.5 {
        5.0
    } else {
        10.0
    };
    nice * mag
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// Keeps at most `max` points (every k-th), the last one included.
pub fn thin(points: Vec<(f64, f64)>, max: usize) -> Vec<(f64, f64)> {
    if points.len() <= max {
        return points;
    }
    let k = points.len().div_ceil(max);
    let last = *points.last().expect("non-empty");
    let mut out: Vec<(f64, f64)> = points.into_iter().step_by(k).collect();
    if out.last() != Some(&last) {
        out.push(last);
    }
    out
}

/// A line chart, `w`×`h` pixels, as an inline `<svg>` element.
pub fn chart(title: &str, x_label: &str, y_label: &str, lines: &[Line], w: f64, h: f64) -> String {
    let (ml, mr, mt, mb) = (52.0, 12.0, 26.0, 38.0);
    let xs = lines.iter().flat_map(|l| l.points.iter().map(|p| p.0));
    let ys = lines.iter().flat_map(|l| {
        l.points
            .iter()
            .map(|p| p.1)
            .chain(l.band.iter().flatten().flat_map(|b| [b.1, b.2]))
    });
    let (x0, x1) = xs.fold((f64::MAX, f64::MIN), |(a, b), x| (a.min(x), b.max(x)));
    let (mut y0, mut y1) = ys
        .filter(|y| y.is_finite())
        .fold((f64::MAX, f64::MIN), |(a, b), y| (a.min(y), b.max(y)));
    let mut s = String::new();
    let _ = write!(
        s,
        r#"<svg class="chart" viewBox="0 0 {w} {h}" width="{w}" height="{h}" role="img" aria-label="{}">"#,
        esc(title)
    );
    let _ = write!(
        s,
        r#"<text x="{}" y="16" class="title">{}</text>"#,
        ml,
        esc(title)
    );
    // The folds start at (MAX, MIN): no finite point leaves x0 > x1.
    let has_data = x0 < x1 && y0 <= y1;
    if !has_data {
        let _ = write!(
            s,
            r#"<text x="{}" y="{}" class="empty">no data</text></svg>"#,
            w / 2.0 - 30.0,
            h / 2.0
        );
        return s;
    }
    if y1 - y0 < 1.0 {
        y0 -= 0.5;
        y1 += 0.5;
    }
    let step = tick_step(y1 - y0, 5);
    y0 = (y0 / step).floor() * step;
    y1 = (y1 / step).ceil() * step;
    let px = |x: f64| ml + (x - x0) / (x1 - x0) * (w - ml - mr);
    let py = |y: f64| mt + (y1 - y) / (y1 - y0) * (h - mt - mb);
    // Grid and axes.
    let mut y = y0;
    while y <= y1 + step * 0.5 {
        let _ = write!(
            s,
            r#"<line x1="{ml}" x2="{}" y1="{py:.1}" y2="{py:.1}" class="grid"/><text x="{}" y="{:.1}" class="tick" text-anchor="end">{}</text>"#,
            w - mr,
            ml - 4.0,
            py(y) + 4.0,
            fmt_tick(y),
            py = py(y)
        );
        y += step;
    }
    let xstep = tick_step(x1 - x0, 6);
    let mut x = (x0 / xstep).ceil() * xstep;
    while x <= x1 + 1e-9 {
        let _ = write!(
            s,
            r#"<text x="{:.1}" y="{}" class="tick" text-anchor="middle">{}</text>"#,
            px(x),
            h - mb + 14.0,
            fmt_tick(x)
        );
        x += xstep;
    }
    let _ = write!(
        s,
        r#"<rect x="{ml}" y="{mt}" width="{}" height="{}" class="frame"/>"#,
        w - ml - mr,
        h - mt - mb
    );
    let _ = write!(
        s,
        r#"<text x="{}" y="{}" class="label" text-anchor="middle">{}</text>"#,
        ml + (w - ml - mr) / 2.0,
        h - 6.0,
        esc(x_label)
    );
    let _ = write!(
        s,
        r#"<text x="12" y="{}" class="label" text-anchor="middle" transform="rotate(-90 12 {})">{}</text>"#,
        mt + (h - mt - mb) / 2.0,
        mt + (h - mt - mb) / 2.0,
        esc(y_label)
    );
    for l in lines {
        if let Some(band) = &l.band {
            let mut d = String::new();
            for (i, (x, _, hi)) in band.iter().enumerate() {
                let _ = write!(
                    d,
                    "{}{:.1},{:.1} ",
                    if i == 0 { "M" } else { "L" },
                    px(*x),
                    py(*hi)
                );
            }
            for (x, lo, _) in band.iter().rev() {
                let _ = write!(d, "L{:.1},{:.1} ", px(*x), py(*lo));
            }
            let _ = write!(
                s,
                r#"<path d="{d}Z" fill="{}" fill-opacity="0.18" stroke="none"/>"#,
                l.color
            );
        }
        let mut d = String::new();
        let mut pen_up = true;
        for (x, y) in &l.points {
            if !y.is_finite() {
                pen_up = true;
                continue;
            }
            let _ = write!(
                d,
                "{}{:.1},{:.1} ",
                if pen_up { "M" } else { "L" },
                px(*x),
                py(*y)
            );
            pen_up = false;
        }
        let _ = write!(
            s,
            r#"<path d="{d}" fill="none" stroke="{}" stroke-width="1.4"><title>{}</title></path>"#,
            l.color,
            esc(l.label)
        );
    }
    // Legend.
    let mut lx = w - mr - 8.0;
    for l in lines.iter().rev() {
        lx -= 8.0 + 7.0 * l.label.len() as f64;
        let _ = write!(
            s,
            r#"<rect x="{lx:.0}" y="8" width="10" height="3" fill="{}"/><text x="{:.0}" y="13" class="legend">{}</text>"#,
            l.color,
            lx + 13.0,
            esc(l.label)
        );
    }
    s.push_str("</svg>");
    s
}

fn fmt_tick(v: f64) -> String {
    let r = (v * 100.0).round() / 100.0;
    if (r - r.round()).abs() < 1e-9 {
        format!("{}", r.round())
    } else {
        format!("{r}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_nice() {
        assert_eq!(tick_step(100.0, 5), 20.0);
        assert_eq!(tick_step(7.0, 5), 1.0); // 1.4 rounds to 1
        assert_eq!(tick_step(9.0, 5), 2.0); // 1.8 rounds to 2
        assert_eq!(tick_step(0.9, 5), 0.2);
    }

    #[test]
    fn a_chart_has_its_lines_and_survives_no_data() {
        let l = Line {
            label: "left",
            color: "#c33",
            points: vec![(0.0, 1.0), (1.0, 3.0)],
            band: None,
        };
        let svg = chart("knee", "s", "°", &[l], 300.0, 200.0);
        assert!(svg.starts_with("<svg") && svg.ends_with("</svg>") && svg.contains("<path d=\"M"));
        let empty = chart("none", "s", "°", &[], 300.0, 200.0);
        assert!(empty.contains("no data"));
    }
}
