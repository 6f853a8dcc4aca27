//! `report.html`: one self-contained page for the welding engineer. Plots are inline SVG, the
//! rectified frame an inline PNG; no scripts, fonts or anything else fetched.

use std::fmt::Write;

/// What the report plots of one profile.
#[derive(Clone, Debug, Default)]
pub struct Row {
    /// Frame number.
    pub frame: usize,
    /// Position along the weld, mm (when the travel speed is known).
    pub at_mm: Option<f64>,
    /// profiles.csv's measures: width, height, toe angles, area, undercuts (NaN = none).
    pub values: Option<[f32; 7]>,
    /// `pass`, `fail` or `unmeasured` (with a spec).
    pub verdict: Option<&'static str>,
    /// The upper limit of the height at this profile (a fixed band or one growing with width).
    pub height_max: Option<f32>,
}

/// A cross-section to draw: the resampled profile and what was measured on it.
#[derive(Clone, Debug, Default)]
pub struct Section {
    /// Frame number.
    pub frame: usize,
    /// Why it is shown (`worst`, `typical`).
    pub why: &'static str,
    /// Lateral position and height above the plate line, mm.
    pub points: Vec<(f32, f32)>,
    /// The toes' lateral positions (a fillet: its toe and the upper plate's edge), mm.
    pub toes: (f32, f32),
    /// Height (a fillet: its upper leg), mm.
    pub height: f32,
    /// Undercut depth beside each toe, mm (NaN = none).
    pub undercut: (f32, f32),
}

/// A rectified left view with the freeze line and the profile row.
#[derive(Clone, Debug, Default)]
pub struct Snapshot {
    /// Frame number.
    pub frame: usize,
    /// Size in px.
    pub width: usize,
    /// Height in px.
    pub height: usize,
    /// Grey pixels, row-major.
    pub pixels: Vec<u8>,
    /// Rectified row of the freeze line.
    pub freeze_row: Option<u32>,
    /// Rectified row of the profile.
    pub profile_row: Option<u32>,
}

/// Tolerances drawn as bands on the plots along the weld.
#[derive(Clone, Copy, Debug, Default)]
pub struct Limits {
    /// Width (a fillet: each leg), mm.
    pub width: Option<(f32, f32)>,
    /// Lowest height (a fillet: each leg), mm.
    pub height_min: Option<f32>,
    /// Smallest toe angle, degrees.
    pub toe_min: Option<f32>,
    /// Deepest undercut, mm.
    pub undercut_max: Option<f32>,
}

/// Everything the report shows.
#[derive(Clone, Debug, Default)]
pub struct Report {
    /// The source the run read.
    pub source: String,
    /// The joint found.
    pub joint: &'static str,
    /// The spec judged against.
    pub spec: Option<String>,
    /// The whole weld's verdict.
    pub verdict: Option<&'static str>,
    /// The worst finding, in words.
    pub worst: Option<String>,
    /// Stretches that did not pass: verdict, first and last frame, rules.
    pub stretches: Vec<(&'static str, usize, usize, String)>,
    /// Tolerance bands.
    pub limits: Limits,
    /// One row per frame.
    pub rows: Vec<Row>,
    /// Cross-sections to draw.
    pub sections: Vec<Section>,
    /// A rectified frame.
    pub snapshot: Option<Snapshot>,
    /// The run's statistics, label and value.
    pub stats: Vec<(String, String)>,
}

const FAIL: &str = "#d62728";
const PASS: &str = "#2ca02c";
const UNMEASURED: &str = "#7f7f7f";
const LINE: &str = "#1f77b4";
const SECOND: &str = "#ff7f0e";

fn verdict_colour(v: &str) -> &'static str {
    match v {
        "pass" => PASS,
        "fail" => FAIL,
        _ => UNMEASURED,
    }
}

/// HTML text with `<`, `>`, `&` and `"` escaped.
fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// Plot area of an SVG chart: `(left, top, width, height)` in px.
const PLOT: (f64, f64, f64, f64) = (60.0, 24.0, 620.0, 150.0);

/// Axis range covering `values` with a margin; `(0, 1)` when there are none.
fn range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let pad = ((hi - lo) * 0.1).max(1e-3);
    (lo - pad, hi + pad)
}

/// Maps data to the plot area.
struct Axes {
    x: (f64, f64),
    y: (f64, f64),
}

impl Axes {
    fn px(&self, x: f64) -> f64 {
        PLOT.0 + (x - self.x.0) / (self.x.1 - self.x.0).max(1e-9) * PLOT.2
    }

    fn py(&self, y: f64) -> f64 {
        PLOT.1 + PLOT.3 - (y - self.y.0) / (self.y.1 - self.y.0).max(1e-9) * PLOT.3
    }

    /// Frame, ticks and labels.
    fn frame(&self, svg: &mut String, x_label: &str, y_label: &str) {
        let (l, t, w, h) = PLOT;
        let _ = write!(
            svg,
            r##"<rect x="{l}" y="{t}" width="{w}" height="{h}" fill="none" stroke="#444"/>"##
        );
        for k in 0..=4 {
            let f = f64::from(k) / 4.0;
            let (xv, yv) = (
                self.x.0 + f * (self.x.1 - self.x.0),
                self.y.0 + f * (self.y.1 - self.y.0),
            );
            let (x, y) = (self.px(xv), self.py(yv));
            let _ = write!(
                svg,
                r##"<text x="{x:.1}" y="{:.1}" font-size="11" text-anchor="middle">{xv:.1}</text><text x="{:.1}" y="{:.1}" font-size="11" text-anchor="end">{yv:.2}</text><line x1="{l}" x2="{:.1}" y1="{y:.1}" y2="{y:.1}" stroke="#ddd"/>"##,
                t + h + 14.0,
                l - 4.0,
                y + 4.0,
                l + w
            );
        }
        let _ = write!(
            svg,
            r##"<text x="{:.1}" y="{:.1}" font-size="11" text-anchor="middle">{}</text><text x="12" y="{:.1}" font-size="11" transform="rotate(-90 12 {:.1})" text-anchor="middle">{}</text>"##,
            l + w / 2.0,
            t + h + 28.0,
            esc(x_label),
            t + h / 2.0,
            t + h / 2.0,
            esc(y_label)
        );
    }
}

/// A polyline through the finite points, broken where a value is missing (a lone point is a
/// dot).
fn polyline(svg: &mut String, axes: &Axes, pts: &[(f64, f64)], colour: &str, dash: &str) {
    for run in pts.split(|p| !p.1.is_finite()) {
        match run {
            [] => {}
            [(x, y)] => {
                let _ = write!(
                    svg,
                    r#"<circle cx="{:.1}" cy="{:.1}" r="2" fill="{colour}"/>"#,
                    axes.px(*x),
                    axes.py(*y)
                );
            }
            _ => {
                let points: Vec<String> = run
                    .iter()
                    .map(|(x, y)| format!("{:.1},{:.1}", axes.px(*x), axes.py(*y)))
                    .collect();
                let _ = write!(
                    svg,
                    r#"<polyline points="{}" fill="none" stroke="{colour}" stroke-width="1.5" stroke-dasharray="{dash}"/>"#,
                    points.join(" ")
                );
            }
        }
    }
}

/// One measure along the weld: its series, the tolerance band, and the stretches that did not
/// pass shaded behind.
struct Series<'a> {
    id: &'a str,
    title: &'a str,
    unit: &'a str,
    /// Labelled values per row.
    lines: Vec<(&'a str, Vec<f64>)>,
    /// Lowest and highest allowed value per row (NaN = no limit).
    band: Vec<(f64, f64)>,
}

impl Report {
    fn xs(&self) -> (Vec<f64>, &'static str) {
        if self.rows.iter().all(|r| r.at_mm.is_some()) && !self.rows.is_empty() {
            let xs = self.rows.iter().map(|r| r.at_mm.unwrap_or(0.0)).collect();
            (xs, "along the weld, mm")
        } else {
            let xs = self.rows.iter().map(|r| r.frame as f64).collect();
            (xs, "frame")
        }
    }

    fn column(&self, k: usize) -> Vec<f64> {
        self.rows
            .iter()
            .map(|r| r.values.map_or(f64::NAN, |v| f64::from(v[k])))
            .collect()
    }

    fn chart(&self, s: &Series<'_>) -> String {
        let (xs, x_label) = self.xs();
        let values = s.lines.iter().flat_map(|l| l.1.iter().copied());
        let bounds = s.band.iter().flat_map(|b| [b.0, b.1]);
        let axes = Axes {
            x: range(xs.iter().copied()),
            y: range(values.chain(bounds)),
        };
        let mut svg = format!(
            r#"<svg id="{}" class="plot" width="700" height="210" viewBox="0 0 700 210" xmlns="http://www.w3.org/2000/svg"><text x="{}" y="14" font-size="13" font-weight="bold">{}</text>"#,
            s.id,
            PLOT.0,
            esc(s.title)
        );
        // Stretches that did not pass, behind everything.
        let step = if xs.len() > 1 {
            (xs[xs.len() - 1] - xs[0]) / (xs.len() - 1) as f64
        } else {
            1.0
        };
        for (i, row) in self.rows.iter().enumerate() {
            if let Some(v) = row.verdict.filter(|v| *v != "pass") {
                let (x0, x1) = (axes.px(xs[i] - step / 2.0), axes.px(xs[i] + step / 2.0));
                let _ = write!(
                    svg,
                    r#"<rect class="stretch-{v}" x="{x0:.1}" y="{}" width="{:.1}" height="{}" fill="{}" fill-opacity="0.25"/>"#,
                    PLOT.1,
                    (x1 - x0).max(1.0),
                    PLOT.3,
                    verdict_colour(v)
                );
            }
        }
        self.band(&mut svg, &axes, &xs, &s.band);
        let colours = [LINE, SECOND];
        for (k, (label, ys)) in s.lines.iter().enumerate() {
            let pts: Vec<(f64, f64)> = xs.iter().copied().zip(ys.iter().copied()).collect();
            let c = colours[k % 2];
            polyline(&mut svg, &axes, &pts, c, "none");
            let _ = write!(
                svg,
                r#"<text x="{:.1}" y="14" font-size="11" fill="{c}">{}</text>"#,
                PLOT.0 + 330.0 + 110.0 * k as f64,
                esc(label)
            );
        }
        axes.frame(&mut svg, x_label, s.unit);
        svg.push_str("</svg>");
        svg
    }

    /// The tolerance: a shaded band where both ends are set, dashed lines where one is.
    fn band(&self, svg: &mut String, axes: &Axes, xs: &[f64], band: &[(f64, f64)]) {
        let both: Vec<(f64, f64, f64)> = xs
            .iter()
            .zip(band)
            .filter(|(_, b)| b.0.is_finite() && b.1.is_finite())
            .map(|(x, b)| (*x, b.0, b.1))
            .collect();
        if both.len() == xs.len() && !both.is_empty() {
            let top: Vec<String> = both
                .iter()
                .map(|p| format!("{:.1},{:.1}", axes.px(p.0), axes.py(p.2)))
                .collect();
            let bottom: Vec<String> = both
                .iter()
                .rev()
                .map(|p| format!("{:.1},{:.1}", axes.px(p.0), axes.py(p.1)))
                .collect();
            let _ = write!(
                svg,
                r#"<polygon class="tolerance" points="{} {}" fill="{PASS}" fill-opacity="0.15" stroke="{PASS}" stroke-opacity="0.6"/>"#,
                top.join(" "),
                bottom.join(" ")
            );
            return;
        }
        for end in [0, 1] {
            let pts: Vec<(f64, f64)> = xs
                .iter()
                .zip(band)
                .map(|(x, b)| (*x, if end == 0 { b.0 } else { b.1 }))
                .collect();
            if pts.iter().any(|p| p.1.is_finite()) {
                svg.push_str(r#"<g class="tolerance">"#);
                polyline(svg, axes, &pts, FAIL, "5 3");
                svg.push_str("</g>");
            }
        }
    }

    fn series(&self) -> Vec<Series<'_>> {
        let n = self.rows.len();
        let l = self.limits;
        let nan = f64::NAN;
        let fixed = |b: Option<(f32, f32)>| {
            vec![b.map_or((nan, nan), |(a, b)| (f64::from(a), f64::from(b))); n]
        };
        let fillet = self.joint == "lap-fillet";
        let height_band = self
            .rows
            .iter()
            .map(|r| {
                (
                    l.height_min.map_or(nan, f64::from),
                    r.height_max.map_or(nan, f64::from),
                )
            })
            .collect();
        let (w_title, h_title) = if fillet {
            ("Lower leg", "Upper leg")
        } else {
            ("Width", "Reinforcement height")
        };
        vec![
            Series {
                id: "plot-width",
                title: w_title,
                unit: "mm",
                lines: vec![(w_title, self.column(0))],
                band: fixed(l.width),
            },
            Series {
                id: "plot-height",
                title: h_title,
                unit: "mm",
                lines: vec![(h_title, self.column(1))],
                band: height_band,
            },
            Series {
                id: "plot-toe",
                title: "Toe angles (180 = flush)",
                unit: "deg",
                lines: vec![("left", self.column(2)), ("right", self.column(3))],
                band: vec![(l.toe_min.map_or(nan, f64::from), nan); n],
            },
            Series {
                id: "plot-undercut",
                title: "Undercut depth",
                unit: "mm",
                lines: vec![("left", self.column(5)), ("right", self.column(6))],
                band: vec![(nan, l.undercut_max.map_or(nan, f64::from)); n],
            },
        ]
    }

    /// The page.
    pub fn html(&self) -> String {
        let mut out = String::from(
            "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>weldstereo report</title><style>body{font-family:sans-serif;margin:24px;color:#222}table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:3px 8px;text-align:left}.verdict{display:inline-block;padding:6px 16px;color:#fff;font-size:22px;font-weight:bold;border-radius:4px}svg{display:block;margin:8px 0}</style></head><body>\n",
        );
        let _ = write!(
            out,
            "<h1>Weld report</h1><p>Source: {} &middot; joint: {}</p>",
            esc(&self.source),
            self.joint
        );
        self.head(&mut out);
        out.push_str("<h2>Along the weld</h2>\n");
        for s in self.series() {
            out.push_str(&self.chart(&s));
            out.push('\n');
        }
        self.stretch_table(&mut out);
        out.push_str("<h2>Cross-sections</h2>\n");
        for s in &self.sections {
            out.push_str(&section_svg(s));
            out.push('\n');
        }
        if let Some(s) = &self.snapshot {
            out.push_str("<h2>Rectified frame</h2>\n");
            out.push_str(&snapshot_svg(s));
        }
        out.push_str("<h2>Run</h2><table id=\"stats\">");
        for (k, v) in &self.stats {
            let _ = write!(out, "<tr><th>{}</th><td>{}</td></tr>", esc(k), esc(v));
        }
        out.push_str("</table>\n</body></html>\n");
        out
    }

    fn head(&self, out: &mut String) {
        match (self.verdict, &self.spec) {
            (Some(v), Some(spec)) => {
                let _ = write!(
                    out,
                    r#"<p><span id="verdict" class="verdict" style="background:{}">{}</span> against <b>{}</b></p>"#,
                    verdict_colour(v),
                    v.to_uppercase(),
                    esc(spec)
                );
                if let Some(w) = &self.worst {
                    let _ = write!(out, "<p>Worst finding: {}</p>", esc(w));
                }
            }
            _ => out.push_str(
                r#"<p id="verdict">No spec given (<code>run --spec</code>): measures only.</p>"#,
            ),
        }
    }

    fn stretch_table(&self, out: &mut String) {
        if self.stretches.is_empty() {
            return;
        }
        out.push_str("<h2>Stretches out of tolerance or unmeasured</h2><table id=\"stretches\"><tr><th>verdict</th><th>frames</th><th>mm along the weld</th><th>rules</th></tr>");
        let at = |f: usize| {
            self.rows
                .iter()
                .find(|r| r.frame == f)
                .and_then(|r| r.at_mm)
                .map_or("-".to_string(), |v| format!("{v:.1}"))
        };
        for (v, a, b, rules) in &self.stretches {
            let _ = write!(
                out,
                r#"<tr><td style="color:{}">{v}</td><td>{a}-{b}</td><td>{}-{}</td><td>{}</td></tr>"#,
                verdict_colour(v),
                at(*a),
                at(*b),
                esc(rules)
            );
        }
        out.push_str("</table>\n");
    }
}

/// A cross-section: the profile, the plate line, the toes, the height and the undercuts.
fn section_svg(s: &Section) -> String {
    // The weld and as much plate again on each side.
    let (a, b) = (s.toes.0.min(s.toes.1), s.toes.0.max(s.toes.1));
    let side = (b - a).max(2.0);
    let shown: Vec<(f32, f32)> = s
        .points
        .iter()
        .copied()
        .filter(|p| (a - side..=b + side).contains(&p.0))
        .collect();
    let xs = shown.iter().map(|p| f64::from(p.0));
    let ys = shown.iter().map(|p| f64::from(p.1));
    let low = [s.undercut.0, s.undercut.1]
        .into_iter()
        .filter(|u| u.is_finite())
        .map(|u| -f64::from(u));
    let axes = Axes {
        x: range(xs),
        y: range(ys.chain(low).chain([0.0, f64::from(s.height)])),
    };
    let mut svg = format!(
        r#"<svg id="section-{}" class="section" width="700" height="210" viewBox="0 0 700 210" xmlns="http://www.w3.org/2000/svg"><text x="{}" y="14" font-size="13" font-weight="bold">Frame {} ({}): height {:.2} mm, width {:.2} mm</text>"#,
        s.frame,
        PLOT.0,
        s.frame,
        s.why,
        s.height,
        (s.toes.1 - s.toes.0).abs()
    );
    let (x0, x1) = (axes.px(axes.x.0), axes.px(axes.x.1));
    let y0 = axes.py(0.0);
    let _ = write!(
        svg,
        r#"<line class="plate" x1="{x0:.1}" x2="{x1:.1}" y1="{y0:.1}" y2="{y0:.1}" stroke="{LINE}" stroke-dasharray="6 3"/>"#
    );
    let pts: Vec<(f64, f64)> = shown
        .iter()
        .map(|p| (f64::from(p.0), f64::from(p.1)))
        .collect();
    polyline(&mut svg, &axes, &pts, "#222", "none");
    for toe in [s.toes.0, s.toes.1] {
        let x = axes.px(f64::from(toe));
        let _ = write!(
            svg,
            r#"<line class="toe" x1="{x:.1}" x2="{x:.1}" y1="{}" y2="{}" stroke="{PASS}" stroke-width="1.5"/>"#,
            PLOT.1,
            PLOT.1 + PLOT.3
        );
    }
    let yh = axes.py(f64::from(s.height));
    let _ = write!(
        svg,
        r#"<line class="height" x1="{x0:.1}" x2="{x1:.1}" y1="{yh:.1}" y2="{yh:.1}" stroke="{SECOND}" stroke-dasharray="3 3"/>"#
    );
    let side = [
        (s.toes.0, s.undercut.0, -1.0),
        (s.toes.1, s.undercut.1, 1.0),
    ];
    for (toe, depth, out) in side {
        if depth.is_finite() && depth > 0.0 {
            let y = axes.py(-f64::from(depth));
            let (a, b) = (axes.px(f64::from(toe)), axes.px(f64::from(toe) + out * 1.0));
            let _ = write!(
                svg,
                r#"<line class="undercut" x1="{a:.1}" x2="{b:.1}" y1="{y:.1}" y2="{y:.1}" stroke="{FAIL}" stroke-width="2"/><text x="{b:.1}" y="{:.1}" font-size="10" fill="{FAIL}">{depth:.2}</text>"#,
                y + 12.0
            );
        }
    }
    axes.frame(&mut svg, "lateral, mm", "height above plate, mm");
    svg.push_str("</svg>");
    svg
}

/// The rectified frame as an inline PNG, with the freeze line and the profile row.
fn snapshot_svg(s: &Snapshot) -> String {
    let mut png = Vec::new();
    let encoded = image::GrayImage::from_raw(s.width as u32, s.height as u32, s.pixels.clone())
        .map(|img| img.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png));
    if !matches!(encoded, Some(Ok(()))) {
        return String::new();
    }
    use base64::Engine;
    let data = base64::engine::general_purpose::STANDARD.encode(&png);
    let (w, h) = (s.width, s.height);
    let mut svg = format!(
        r#"<svg id="snapshot" width="{w}" height="{h}" viewBox="0 0 {w} {h}" xmlns="http://www.w3.org/2000/svg"><image width="{w}" height="{h}" href="data:image/png;base64,{data}"/>"#
    );
    for (row, colour, label) in [
        (s.freeze_row, SECOND, "freeze line"),
        (s.profile_row, "#17becf", "profile row"),
    ] {
        if let Some(r) = row {
            let _ = write!(
                svg,
                r#"<line x1="0" x2="{w}" y1="{r}.5" y2="{r}.5" stroke="{colour}" stroke-width="1.5"/><text x="6" y="{}" font-size="12" fill="{colour}">{label} (row {r})</text>"#,
                r.saturating_sub(4)
            );
        }
    }
    let _ = write!(
        svg,
        r##"<text x="6" y="{}" font-size="12" fill="#fff">frame {}</text></svg>"##,
        h.saturating_sub(6),
        s.frame
    );
    svg
}

#[cfg(test)]
mod tests {
    use super::*;

    fn report() -> Report {
        let rows = (0..10)
            .map(|f| Row {
                frame: f,
                at_mm: Some(f as f64 * 0.2),
                values: (f != 4).then_some([8.0, 2.0, 125.0, 130.0, 11.0, 0.1, f32::NAN]),
                verdict: Some(match f {
                    4 => "unmeasured",
                    6 | 7 => "fail",
                    _ => "pass",
                }),
                height_max: Some(3.0),
            })
            .collect();
        Report {
            source: "mock <test>".into(),
            joint: "bead",
            spec: Some("iso5817:C:8".into()),
            verdict: Some("fail"),
            worst: Some("width 1.2 mm under".into()),
            stretches: vec![("fail", 6, 7, "width".into())],
            limits: Limits {
                width: Some((7.0, 9.0)),
                toe_min: Some(110.0),
                undercut_max: Some(0.5),
                ..Limits::default()
            },
            rows,
            sections: vec![Section {
                frame: 6,
                why: "worst",
                points: (0..50).map(|i| (i as f32 * 0.1, 0.0)).collect(),
                toes: (1.0, 4.0),
                height: 2.0,
                undercut: (0.2, f32::NAN),
            }],
            snapshot: Some(Snapshot {
                frame: 0,
                width: 8,
                height: 6,
                pixels: vec![128; 48],
                freeze_row: Some(2),
                profile_row: Some(4),
            }),
            stats: vec![("frames".into(), "10".into())],
        }
    }

    #[test]
    fn the_page_is_self_contained_and_holds_every_part() {
        let html = report().html();
        for id in [
            "id=\"verdict\"",
            "id=\"plot-width\"",
            "id=\"plot-height\"",
            "id=\"plot-toe\"",
            "id=\"plot-undercut\"",
            "id=\"section-6\"",
            "id=\"snapshot\"",
            "id=\"stretches\"",
            "id=\"stats\"",
            "class=\"tolerance\"",
            "class=\"stretch-fail\"",
            "class=\"stretch-unmeasured\"",
            "class=\"undercut\"",
            "data:image/png;base64,",
        ] {
            assert!(html.contains(id), "{id}");
        }
        // Nothing fetched: the only URL is SVG's namespace name.
        let fetched = html.replace("xmlns=\"http://www.w3.org/2000/svg\"", "");
        assert!(!fetched.contains("http"), "a URL besides the SVG namespace");
        assert!(!fetched.contains("<script"));
        // The unmeasured frame breaks the width line in two.
        let width = html.split("id=\"plot-width\"").nth(1).unwrap();
        let width = width.split("</svg>").next().unwrap();
        assert_eq!(width.matches("<polyline").count(), 2);
    }

    #[test]
    fn text_is_escaped() {
        assert_eq!(esc("<a & \"b\">"), "&lt;a &amp; &quot;b&quot;&gt;");
        let mut r = report();
        r.source = "<script>".into();
        assert!(!r.html().contains("<script>"));
    }
}
