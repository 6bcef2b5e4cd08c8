//! The self-contained HTML report: angle curves over time, gait-cycle
//! curves left against right with SD bands, range of motion, gait figures,
//! calibration quality. Builds a string; the caller writes it.

pub mod session;
pub mod svg;

use crate::kinematics::gait::GaitAnalysis;
use crate::kinematics::stats::AngleStats;
use crate::kinematics::{AngleKind, Calibration, Joint, JointKind, SEGMENTS, Side};
use crate::model::AngleSeries;
use std::fmt::Write;
use svg::{Line, chart, thin};

const LEFT: &str = "#1f6fb4";
const RIGHT: &str = "#d0342c";
const KINDS: [JointKind; 3] = [JointKind::Hip, JointKind::Knee, JointKind::Ankle];

/// What the report shows of a calibration, from the domain value or from
/// a stored one fetched over the API.
pub struct CalibrationView {
    pub headline: String,
    /// Per sensor: segment name, stillness in degrees, samples.
    pub sensors: Vec<(String, f64, usize)>,
    /// The walking calibration's fit, a line per figure.
    pub fit: Vec<String>,
    pub warnings: Vec<String>,
}

impl From<&Calibration> for CalibrationView {
    fn from(c: &Calibration) -> CalibrationView {
        CalibrationView {
            headline: format!(
                "{} on {} frames · heading {:.1}° · pelvis forward axis {}",
                c.method.name(),
                c.window_frames,
                c.heading_rad.to_degrees(),
                c.pelvis_forward_axis
            ),
            sensors: SEGMENTS
                .iter()
                .map(|s| {
                    (
                        s.name().to_owned(),
                        c.quality[s.index()].stillness_deg,
                        c.quality[s.index()].samples,
                    )
                })
                .collect(),
            fit: c.walking.as_ref().map(|w| w.lines()).unwrap_or_default(),
            warnings: c.warnings.clone(),
        }
    }
}

/// Everything a report can show; what is `None` is left out, and says so.
pub struct Report<'a> {
    pub title: String,
    pub source: String,
    pub generated_at: String,
    pub angles: Option<&'a AngleSeries>,
    /// Per-angle figures when the frames themselves are not at hand (a
    /// stored session): `(column, min, max, mean)`.
    pub summary_rows: Vec<(String, f64, f64, f64)>,
    pub calibration: Option<CalibrationView>,
    pub gait: Option<&'a GaitAnalysis>,
    pub repetitions: Option<(Joint, usize)>,
    pub notes: Vec<String>,
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

fn title_case(s: &str) -> String {
    let s = s.replace('_', " ");
    let mut c = s.chars();
    c.next()
        .map(|f| f.to_uppercase().collect::<String>() + c.as_str())
        .unwrap_or_default()
}

const STYLE: &str = "body{font:14px/1.45 system-ui,-apple-system,Segoe UI,Roboto,sans-serif;color:#222;margin:24px auto;max-width:1180px;padding:0 16px}
h1{font-size:22px;margin:0 0 4px}h2{font-size:17px;margin:28px 0 8px;border-bottom:1px solid #ddd;padding-bottom:4px}
.meta{color:#666;font-size:13px}.grid{display:grid;grid-template-columns:repeat(3,1fr);gap:8px}
table{border-collapse:collapse;font-size:13px}td,th{padding:3px 10px;border-bottom:1px solid #eee;text-align:right}th:first-child,td:first-child{text-align:left}
th{background:#f6f6f6}.figures{display:flex;gap:28px;flex-wrap:wrap}.figure b{display:block;font-size:20px}
.warn{color:#a15c00}.chart{background:#fff}.chart .title{font-weight:600;font-size:12px}.chart .tick,.chart .legend{font-size:10px;fill:#555}
.chart .label{font-size:10px;fill:#777}.chart .grid{stroke:#eee}.chart .frame{fill:none;stroke:#ccc}.chart .empty{fill:#999}
.note{color:#666;font-size:12px}";

impl Report<'_> {
    pub fn render(&self) -> String {
        let mut h = String::new();
        let _ = write!(
            h,
            "<!DOCTYPE html><html lang=\"en\"><head><meta charset=\"utf-8\"><title>{}</title><style>{STYLE}</style></head><body>",
            esc(&self.title)
        );
        let _ = write!(
            h,
            "<h1>{}</h1><div class=\"meta\">{} · generated {}",
            esc(&self.title),
            esc(&self.source),
            esc(&self.generated_at)
        );
        if let Some(a) = self.angles {
            let dur = a
                .times
                .last()
                .zip(a.times.first())
                .map_or(0.0, |(b, a)| b - a);
            let _ = write!(h, " · {} frames, {dur:.1} s", a.len());
        }
        h.push_str(" · angles in degrees, ISB conventions (see docs/CONVENTIONS.md)</div>");
        self.figures(&mut h);
        self.rom_table(&mut h);
        self.cycle_charts(&mut h);
        self.time_charts(&mut h);
        self.calibration_section(&mut h);
        if !self.notes.is_empty() {
            h.push_str("<h2>Import</h2><ul class=\"note\">");
            for n in &self.notes {
                let _ = write!(h, "<li>{}</li>", esc(n));
            }
            h.push_str("</ul>");
        }
        h.push_str("</body></html>\n");
        h
    }

    fn figures(&self, h: &mut String) {
        h.push_str("<h2>Summary</h2><div class=\"figures\">");
        let fig = |h: &mut String, label: &str, value: String| {
            let _ = write!(
                h,
                "<div class=\"figure\"><b>{}</b>{}</div>",
                esc(&value),
                esc(label)
            );
        };
        if let Some(g) = self.gait {
            fig(
                h,
                "cadence (steps/min)",
                format!("{:.1}", g.cadence_steps_per_min),
            );
            for s in [&g.left, &g.right] {
                let side = if s.side == Side::Left {
                    "left"
                } else {
                    "right"
                };
                fig(h, &format!("{side} strides"), s.strides.to_string());
                fig(
                    h,
                    &format!("{side} stride time (s), CV"),
                    format!(
                        "{:.3} · {:.1} %",
                        s.stride_time_mean_s, s.stride_time_cv_pct
                    ),
                );
                fig(
                    h,
                    &format!("{side} stance"),
                    s.stance_fraction
                        .map_or("no toe-off found".to_owned(), |f| {
                            format!("{:.0} %", 100.0 * f)
                        }),
                );
            }
        } else if let Some((joint, n)) = self.repetitions {
            fig(
                h,
                &format!(
                    "repetitions (from {})",
                    joint.angle_column(AngleKind::Flexion)
                ),
                n.to_string(),
            );
        } else {
            fig(h, "gait figures", "n/a".into());
        }
        h.push_str("</div>");
        if self.gait.is_none() {
            h.push_str("<p class=\"note\">No gait cycles: the recording is not walking, or only angles (no orientations) were given.</p>");
        }
    }

    fn rom_table(&self, h: &mut String) {
        h.push_str("<h2>Range of motion</h2><table><tr><th>angle</th><th>left min</th><th>left max</th><th>left range</th><th>right min</th><th>right max</th><th>right range</th><th>L/R symmetry of cycle ROM</th></tr>");
        let mut stats = AngleStats::default();
        if let Some(a) = self.angles {
            for f in &a.frames {
                stats.push(f);
            }
        }
        for (jk, kind) in KINDS.into_iter().enumerate() {
            for angle in AngleKind::ALL {
                let name = format!(
                    "{} {}",
                    kind.name(),
                    kind.angle_names()[angle.index()].replace('_', " ")
                );
                let _ = write!(h, "<tr><td>{}</td>", esc(&title_case(&name)));
                for side in [Side::Left, Side::Right] {
                    let j = Joint::new(side, kind);
                    let from_rows = self
                        .summary_rows
                        .iter()
                        .find(|r| r.0 == j.angle_column(angle))
                        .map(|r| (r.1, r.2));
                    match stats
                        .get(j.index(), angle.index())
                        .map(|s| (s.min, s.max))
                        .or(from_rows)
                    {
                        Some((lo, hi)) => {
                            let _ = write!(
                                h,
                                "<td>{lo:.1}</td><td>{hi:.1}</td><td>{:.1}</td>",
                                hi - lo
                            );
                        }
                        None => h.push_str("<td>–</td><td>–</td><td>–</td>"),
                    }
                }
                match self.gait {
                    Some(g) => {
                        let _ =
                            write!(h, "<td>{:.1} %</td>", g.rom_symmetry_pct[jk][angle.index()]);
                    }
                    None => h.push_str("<td>–</td>"),
                }
                h.push_str("</tr>");
            }
        }
        h.push_str("</table>");
    }

    fn cycle_charts(&self, h: &mut String) {
        let Some(g) = self.gait else { return };
        h.push_str("<h2>Gait cycle (mean ± SD over strides, 0 % = initial contact)</h2><div class=\"grid\">");
        for (jk, kind) in KINDS.into_iter().enumerate() {
            for angle in AngleKind::ALL {
                let k = angle.index();
                let line = |s: &crate::kinematics::gait::SideGait,
                            label: &'static str,
                            color: &'static str| Line {
                    label,
                    color,
                    points: (0..101)
                        .map(|p| (p as f64, s.cycle_mean[jk][k][p]))
                        .collect(),
                    band: Some(
                        (0..101)
                            .map(|p| {
                                (
                                    p as f64,
                                    s.cycle_mean[jk][k][p] - s.cycle_sd[jk][k][p],
                                    s.cycle_mean[jk][k][p] + s.cycle_sd[jk][k][p],
                                )
                            })
                            .collect(),
                    ),
                };
                let title = title_case(&format!(
                    "{} {}",
                    kind.name(),
                    kind.angle_names()[k].replace('_', " ")
                ));
                h.push_str(&chart(
                    &title,
                    "% gait cycle",
                    "degrees",
                    &[line(&g.left, "left", LEFT), line(&g.right, "right", RIGHT)],
                    370.0,
                    210.0,
                ));
            }
        }
        h.push_str("</div>");
    }

    fn time_charts(&self, h: &mut String) {
        let Some(a) = self.angles else {
            h.push_str("<h2>Angles over time</h2><p class=\"note\">The frames are not part of this source (a stored session keeps its summary).</p>");
            return;
        };
        h.push_str("<h2>Angles over time</h2><div class=\"grid\">");
        for kind in KINDS {
            for angle in AngleKind::ALL {
                let line = |side: Side, label: &'static str, color: &'static str| Line {
                    label,
                    color,
                    points: thin(
                        a.times
                            .iter()
                            .zip(a.column(Joint::new(side, kind), angle))
                            .map(|(t, v)| (*t, v.unwrap_or(f64::NAN)))
                            .collect(),
                        1200,
                    ),
                    band: None,
                };
                let title = title_case(&format!(
                    "{} {}",
                    kind.name(),
                    kind.angle_names()[angle.index()].replace('_', " ")
                ));
                h.push_str(&chart(
                    &title,
                    "time (s)",
                    "degrees",
                    &[
                        line(Side::Left, "left", LEFT),
                        line(Side::Right, "right", RIGHT),
                    ],
                    370.0,
                    200.0,
                ));
            }
        }
        h.push_str("</div>");
    }

    fn calibration_section(&self, h: &mut String) {
        let Some(c) = &self.calibration else { return };
        let _ = write!(
            h,
            "<h2>Calibration</h2><p>{}</p><table><tr><th>sensor</th><th>stillness (°)</th><th>samples</th></tr>",
            esc(&c.headline)
        );
        for (name, stillness, samples) in &c.sensors {
            let _ = write!(
                h,
                "<tr><td>{}</td><td>{stillness:.3}</td><td>{samples}</td></tr>",
                esc(name)
            );
        }
        h.push_str("</table>");
        for line in &c.fit {
            let _ = write!(h, "<p>{}</p>", esc(line));
        }
        for w in &c.warnings {
            let _ = write!(h, "<p class=\"warn\">warning: {}</p>", esc(w));
        }
    }
}
