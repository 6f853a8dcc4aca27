//! The host side of the firmware self-test: the checksums the firmware must print, and the
//! instructions per operation its counts give.

use weldstereo_core::quality::{Joint, SpecSource};
use weldstereo_core::selftest::{self, Checksums, DISPARITIES, HEIGHT, WIDTH};

/// The firmware's line starting `prefix` must be `host`.
fn same_line(output: &str, prefix: &str, host: &str) -> Result<(), String> {
    let got = output
        .lines()
        .find(|l| l.starts_with(prefix))
        .ok_or_else(|| format!("firmware output: no `{}` line", prefix.trim()))?;
    if got.trim() != host {
        return Err(format!(
            "firmware and host differ:\n  firmware: {got}\n  host:     {host}"
        ));
    }
    Ok(())
}

/// The self-test line, as the firmware prints it.
///
/// ```
/// let line = weldstereo_sim::firmware::host_line().unwrap();
/// assert!(line.starts_with("selftest rows=48 "));
/// ```
pub fn host_line() -> Result<String, String> {
    let mut storage = vec![0u64; selftest::STORAGE_WORDS];
    let c = selftest::run(&mut storage).map_err(|e| e.to_string())?;
    Ok(line(&c))
}

/// The spec the firmware compiles in unless built with `WELDSTEREO_SPEC`
/// (`firmware-sim/firmware/spec.toml`).
pub const DEFAULT_SPEC: &str = include_str!("../firmware/spec.toml");

/// A spec file's text (the format of `weldstereo run --spec`), checked for both joints.
///
/// ```
/// use weldstereo_sim::firmware::{spec, DEFAULT_SPEC};
/// assert!(spec(DEFAULT_SPEC).is_ok());
/// let e = spec("standard = \"iso5817:C:2\"").unwrap_err();
/// assert!(e.contains("t > 3 mm"), "{e}");
/// ```
pub fn spec(text: &str) -> Result<SpecSource, String> {
    let source: SpecSource = toml::from_str(text).map_err(|e| e.message().to_string())?;
    for joint in [Joint::Butt, Joint::Fillet] {
        source.build(joint).map_err(|e| e.to_string())?;
    }
    Ok(source)
}

/// The verdict line, as the firmware built with `source` prints it: the built-in section
/// judged against it.
///
/// ```
/// use weldstereo_sim::firmware::{spec, verdict_line, DEFAULT_SPEC};
/// let line = verdict_line(&spec(DEFAULT_SPEC).unwrap()).unwrap();
/// assert!(line.starts_with("verdict spec=iso5817:B:10 verdict=fail "), "{line}");
/// ```
pub fn verdict_line(source: &SpecSource) -> Result<String, String> {
    let (j, judged) = selftest::judge(source).map_err(|e| e.to_string())?;
    let findings: Vec<String> = j.findings.iter().map(|f| f.to_string()).collect();
    let standard = source.standard.map_or("none".into(), |s| s.to_string());
    Ok(format!(
        "verdict spec={standard} verdict={} judged={judged:08x} findings={}",
        j.verdict.name(),
        findings.join(",")
    ))
}

fn line(c: &Checksums) -> String {
    format!(
        "selftest rows={} valid={} disparity={:08x} profile={:08x} rectified={:08x} section={:08x}",
        c.rows, c.valid, c.disparity, c.profile, c.rectified, c.section
    )
}

/// Instructions per pixel, per cost cell and per profile from the firmware's counts, the
/// stages' shares, and the model's prediction of a configuration it was not fitted on.
#[derive(Clone, Debug, PartialEq)]
pub struct Calibration {
    /// Per pixel of a matched row.
    pub per_pixel: f64,
    /// Per cost cell.
    pub per_cell: f64,
    /// Per profile measure.
    pub per_profile: f64,
    /// Per rectified pixel pair (both cameras).
    pub per_rectified_pixel: f64,
    /// The built-in weld frame's section stage, row by row to its measures
    /// ([`selftest::weld_section`]).
    pub per_section: f64,
    /// Measured instructions of each stage over the frame: `(stage, instructions)`.
    pub stages: Vec<(&'static str, f64)>,
    /// Configurations the fit did not see: (disparities, the model's prediction, measured).
    /// 48 runs the same 16-lane code as 16 and 32; 24 runs the exact scalar path for ranges
    /// that are not a multiple of 16.
    pub held_out: Vec<(u16, f64, f64)>,
}

/// Parse the firmware's `instructions ...` line. 16 and 32 disparities over the same pixels
/// separate the cost per cell from the cost per pixel; 48 and 24 disparities check the fit.
///
/// ```
/// use weldstereo_sim::firmware::calibration;
/// let line = "instructions base=1000000 d24=1250000 d32=1500000 d48=2000000 no_median=900000 \
///             no_lr=950000 no_subpixel=990000 four_paths=800000 profile=7 rectify=4608 \
///             section=9 loop_2000000=2000000";
/// let c = calibration(line).unwrap();
/// assert!((c.per_cell - 500000.0 / (96.0 * 48.0 * 16.0)).abs() < 1e-9);
/// assert!(c.held_out.iter().all(|(_, p, m)| (p - m).abs() < 1.0));
/// assert!(c.stages.contains(&("median", 100000.0)));
/// assert_eq!(c.per_rectified_pixel, 1.0);
/// ```
pub fn calibration(line: &str) -> Result<Calibration, String> {
    let field = |name: &str| -> Result<f64, String> {
        line.split_whitespace()
            .find_map(|kv| kv.strip_prefix(name)?.strip_prefix('='))
            .and_then(|v| v.parse().ok())
            .ok_or_else(|| format!("firmware output: no {name}= in `{line}`"))
    };
    let (base, wide) = (field("base")?, field("d32")?);
    let pixels = (WIDTH * HEIGHT) as f64;
    let per_cell = (wide - base) / (pixels * DISPARITIES as f64);
    let per_pixel = (base - per_cell * pixels * DISPARITIES as f64) / pixels;
    let loop_count = field("loop_2000000")?;
    if (loop_count - 2.0e6).abs() > 100.0 {
        return Err(format!(
            "firmware output: the 2 M instruction loop counted {loop_count}: the counter's scale is off"
        ));
    }
    let mut stages = Vec::new();
    for (stage, without) in [
        ("median", "no_median"),
        ("left-right check", "no_lr"),
        ("subpixel", "no_subpixel"),
        ("path from the right", "four_paths"),
    ] {
        stages.push((stage, base - field(without)?));
    }
    let rest: f64 = stages.iter().map(|(_, v)| v).sum();
    stages.push(("census, costs, 4 causal paths, selection", base - rest));
    let mut held_out = Vec::new();
    for d in [48u16, 24] {
        let predicted = pixels * (per_pixel + per_cell * d as f64);
        held_out.push((d, predicted, field(&format!("d{d}"))?));
    }
    Ok(Calibration {
        per_pixel,
        per_cell,
        per_profile: field("profile")?,
        per_rectified_pixel: field("rectify")? / pixels,
        per_section: field("section")?,
        stages,
        held_out,
    })
}

/// Compare the firmware's output with the host: the checksums exactly, the instruction counts
/// within `tolerance` (a fraction) of `board`'s. Returns what was found.
/// The verdict line, judged against `source`, must match too.
pub fn check(
    output: &str,
    board: &crate::board::Board,
    tolerance: f64,
    source: &SpecSource,
) -> Result<String, String> {
    let host = host_line()?;
    same_line(output, "selftest ", &host)?;
    let verdict = verdict_line(source)?;
    same_line(output, "verdict ", &verdict)?;
    let counts = output
        .lines()
        .find(|l| l.starts_with("instructions "))
        .ok_or("firmware output: no instructions line")?;
    let c = calibration(counts)?;
    if board.instructions_per_pixel <= 0.0 {
        return Err(format!(
            "board {} has no self-test calibration (instructions_per_pixel and the rest)",
            board.name
        ));
    }
    let mut off = Vec::new();
    for (name, got, want) in [
        ("per pixel", c.per_pixel, board.instructions_per_pixel),
        ("per cell", c.per_cell, board.instructions_per_cell),
        ("per profile", c.per_profile, board.instructions_per_profile),
        (
            "per rectified pixel",
            c.per_rectified_pixel,
            board.instructions_per_rectified_pixel,
        ),
        ("per section", c.per_section, board.instructions_per_section),
    ] {
        if (got - want).abs() > tolerance * want {
            off.push(format!(
                "{name}: measured {got:.1}, board {} has {want:.1}",
                board.name
            ));
        }
    }
    if !off.is_empty() {
        return Err(format!(
            "instruction counts moved more than {:.0} % (update the board files if intended): {}",
            tolerance * 100.0,
            off.join("; ")
        ));
    }
    let mut lines = vec![
        format!("{host}: equal to the firmware's"),
        format!("{verdict}: equal to the firmware's"),
        format!(
            "instructions per pixel {:.1}, per cell {:.1}, per profile {:.0}, per rectified pixel pair {:.1}, per section {:.0}",
            c.per_pixel, c.per_cell, c.per_profile, c.per_rectified_pixel, c.per_section
        ),
    ];
    for (stage, n) in &c.stages {
        lines.push(format!("  {stage}: {n:.0} instructions over the frame"));
    }
    for (d, p, m) in &c.held_out {
        lines.push(format!(
            "{d} disparities: model {p:.0}, measured {m:.0} instructions ({:+.2} %)",
            (p - m) / m * 100.0
        ));
    }
    Ok(lines.join("\n"))
}
