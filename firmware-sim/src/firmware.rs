//! The host side of the firmware self-test: the checksums the firmware must print, and the
//! instructions per operation its counts give.

use weldstereo_core::selftest::{self, Checksums, DISPARITIES, HEIGHT, WIDTH};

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

fn line(c: &Checksums) -> String {
    format!(
        "selftest rows={} valid={} disparity={:08x} profile={:08x}",
        c.rows, c.valid, c.disparity, c.profile
    )
}

/// Instructions per pixel, per cost cell and per profile from the firmware's counts.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Calibration {
    /// Per pixel of a matched row.
    pub per_pixel: f64,
    /// Per cost cell.
    pub per_cell: f64,
    /// Per profile measure.
    pub per_profile: f64,
}

/// Parse the firmware's `instructions ...` line. Two disparity ranges over the same pixels
/// separate the cost per cell from the cost per pixel.
///
/// ```
/// use weldstereo_sim::firmware::calibration;
/// let c = calibration("instructions match_16=1000000 match_32=1500000 profile=7 loop_2000000=2000000").unwrap();
/// assert!((c.per_cell - 500000.0 / (96.0 * 48.0 * 16.0)).abs() < 1e-9);
/// ```
pub fn calibration(line: &str) -> Result<Calibration, String> {
    let field = |name: &str| -> Result<f64, String> {
        line.split_whitespace()
            .find_map(|kv| kv.strip_prefix(name)?.strip_prefix('='))
            .and_then(|v| v.parse().ok())
            .ok_or_else(|| format!("firmware output: no {name}= in `{line}`"))
    };
    let narrow = field(&format!("match_{DISPARITIES}"))?;
    let wide = field(&format!("match_{}", DISPARITIES * 2))?;
    let pixels = (WIDTH * HEIGHT) as f64;
    let per_cell = (wide - narrow) / (pixels * DISPARITIES as f64);
    let per_pixel = (narrow - per_cell * pixels * DISPARITIES as f64) / pixels;
    let loop_count = field("loop_2000000")?;
    if (loop_count - 2.0e6).abs() > 100.0 {
        return Err(format!(
            "firmware output: the 2 M instruction loop counted {loop_count}: the counter's scale is off"
        ));
    }
    Ok(Calibration {
        per_pixel,
        per_cell,
        per_profile: field("profile")?,
    })
}

/// Compare the firmware's output with the host: the checksums exactly, the instruction counts
/// within `tolerance` (a fraction) of `board`'s. Returns what was found.
pub fn check(output: &str, board: &crate::board::Board, tolerance: f64) -> Result<String, String> {
    let host = host_line()?;
    let got = output
        .lines()
        .find(|l| l.starts_with("selftest "))
        .ok_or("firmware output: no selftest line")?;
    if got.trim() != host {
        return Err(format!(
            "firmware and host differ:\n  firmware: {got}\n  host:     {host}"
        ));
    }
    let counts = output
        .lines()
        .find(|l| l.starts_with("instructions "))
        .ok_or("firmware output: no instructions line")?;
    let c = calibration(counts)?;
    let mut off = Vec::new();
    for (name, got, want) in [
        ("per pixel", c.per_pixel, board.instructions_per_pixel),
        ("per cell", c.per_cell, board.instructions_per_cell),
        ("per profile", c.per_profile, board.instructions_per_profile),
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
    Ok(format!(
        "{host}: equal to the firmware's; instructions per pixel {:.1}, per cell {:.1}, per profile {:.0}",
        c.per_pixel, c.per_cell, c.per_profile
    ))
}
