//! Golden vectors for an HDL test bench: the self-test frame through each stage, row by row,
//! in plain text.
//!
//! Files in the output folder, one line per image row, values separated by spaces:
//! - `left.txt`, `right.txt`: rectified pixels (the self-test frame is already rectified), u8;
//! - `census_left.txt`, `census_right.txt`: census words (5x5 window, 24 bits, the comparison
//!   order of `weldstereo_core::census::CensusConfig::comparisons`), hex, per centre row;
//! - `costs.txt`: per centre row, per pixel `x`, the `D` matching costs for disparities
//!   `0..D` (Hamming distance plus the intensity term, u8), pixel after pixel;
//! - `disparity.txt`: the matcher's output, u16 in 1/16 px, 65535 = invalid;
//! - `profile.txt`: the bead section's bins (mm) on the first line, then `name value` lines of
//!   its measures;
//! - `README.txt`: this description and the configuration.

use std::fmt::Write as _;
use std::path::Path;
use weldstereo_core::census::{match_census_costs, Census};
use weldstereo_core::pipeline::StereoMatcher;
use weldstereo_core::profile::{measure, MeasureConfig};
use weldstereo_core::selftest::{self, HEIGHT, WIDTH};
use weldstereo_core::storage::Carver;

fn join<T: std::fmt::Display>(v: impl IntoIterator<Item = T>) -> String {
    v.into_iter()
        .map(|x| x.to_string())
        .collect::<Vec<_>>()
        .join(" ")
}

/// Write the vectors into `dir`.
pub fn write(dir: &Path) -> Result<(), String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let cfg = selftest::config();
    let (mut l, mut r) = ([0u8; WIDTH], [0u8; WIDTH]);
    let (mut left, mut right) = (String::new(), String::new());
    let (mut cl, mut cr, mut costs) = (String::new(), String::new(), String::new());
    let mut storage = vec![0u64; selftest::STORAGE_WORDS];
    let mut carver = Carver::new(&mut storage);
    let mut census = Census::new(cfg.census, WIDTH, &mut carver).map_err(|e| e.to_string())?;
    let num = cfg.num_disparities;
    let mut cost_row = vec![0u8; WIDTH * num as usize];
    let mut emit = |census: &Census<'_>, cl: &mut String, cr: &mut String, costs: &mut String| {
        let words = |w: &weldstereo_core::census::Words<'_>, rev: bool| {
            join((0..WIDTH).map(|x| {
                let i = if rev { WIDTH - 1 - x } else { x };
                format!("{:06x}", w.get(i).unwrap_or(0))
            }))
        };
        let _ = writeln!(cl, "{}", words(&census.left, false));
        let _ = writeln!(cr, "{}", words(&census.right_reversed, true));
        match_census_costs(census, cfg.intensity, cfg.min_disparity, num, &mut cost_row);
        let _ = writeln!(costs, "{}", join(cost_row.iter()));
    };
    for y in 0..HEIGHT {
        selftest::row(y, false, &mut l);
        selftest::row(y, true, &mut r);
        let _ = writeln!(left, "{}", join(l.iter()));
        let _ = writeln!(right, "{}", join(r.iter()));
        if census.push(&l, &r).is_some() {
            emit(&census, &mut cl, &mut cr, &mut costs);
        }
    }
    while census.flush().is_some() {
        emit(&census, &mut cl, &mut cr, &mut costs);
    }
    let mut storage = vec![0u64; selftest::STORAGE_WORDS];
    let mut m = StereoMatcher::new(cfg, &mut storage).map_err(|e| e.to_string())?;
    let mut out = [0u16; WIDTH];
    let mut disparity = String::new();
    for y in 0..HEIGHT {
        selftest::row(y, false, &mut l);
        selftest::row(y, true, &mut r);
        if let Ok(Some(_)) = m.push_row(&l, &r, &mut out) {
            let _ = writeln!(disparity, "{}", join(out.iter()));
        }
    }
    while m.finish(&mut out).is_some() {
        let _ = writeln!(disparity, "{}", join(out.iter()));
    }
    let bins: Vec<f32> = (0..selftest::BINS).map(selftest::section_height).collect();
    let mut profile = format!("{}\n", join(bins.iter()));
    if let Ok(p) = measure(&bins, -8.0, 0.1, &MeasureConfig::default()) {
        let names = [
            "width_mm",
            "height_mm",
            "toe_left_deg",
            "toe_right_deg",
            "area_mm2",
            "undercut_left_mm",
            "undercut_right_mm",
        ];
        for (name, v) in names.iter().zip(p.values()) {
            let _ = writeln!(profile, "{name} {v}");
        }
    }
    let readme = format!(
        "weldstereo golden vectors: the core's self-test frame ({WIDTH}x{HEIGHT}) through each stage.\n\
         census {}x{} (centre-symmetric: {}), disparities {}..{}, intensity term shift {} cap {},\n\
         SGM P1/P2 and paths as weldstereo_core::pipeline::StereoConfig::new, no occlusion fill (weldstereo_core::selftest::config). See firmware-sim/src/vectors.rs for the files.\n",
        cfg.census.width,
        cfg.census.height,
        cfg.census.symmetric,
        cfg.min_disparity,
        cfg.min_disparity + num,
        cfg.intensity.shift,
        cfg.intensity.cap
    );
    for (name, text) in [
        ("left.txt", &left),
        ("right.txt", &right),
        ("census_left.txt", &cl),
        ("census_right.txt", &cr),
        ("costs.txt", &costs),
        ("disparity.txt", &disparity),
        ("profile.txt", &profile),
        ("README.txt", &readme),
    ] {
        let p = dir.join(name);
        std::fs::write(&p, text).map_err(|e| format!("{}: {e}", p.display()))?;
    }
    Ok(())
}
