//! The pool stage on real arc light: 69 HDR frames of a TIG weld on 2 mm aluminium 5083
//! (`../shared/data/real_weld/tig_al5083/`, one view, 800x974, torch at the top, the bead
//! running down the image), against freeze rows marked by eye.
//!
//! The data lives beside the project, not in it: without it these tests skip with a message,
//! unless `WELDSTEREO_REQUIRE_DATA=1` (CI sets it), which makes them fail instead.

use std::path::PathBuf;
use std::process::Command;
use weldstereo_core::profile::levels::Levels;
use weldstereo_host::image_io::{self, Grey};
use weldstereo_host::pool::{find, levels_of, PoolSettings};

/// Freeze rows marked by eye: frame number, marked row, how it was judged. Marked on 3x crops
/// (rows 700-880, columns 360-620) contrast-stretched between the 2nd and 99.5th percentile,
/// with ticks every 5 rows, and checked on the unstretched crop and on the mean profile of the
/// 21-31 columns around the pool's centre. The mark is the pool's trailing edge on its centre
/// line: where the smooth, bright molten surface (the arc's mirror, with floating oxide on it)
/// gives way to the duller, rippled bead. A dark oxide raft floats, so the pool reaches at
/// least its lower edge. The edge is a brightness ramp 15-40 rows long on these frames, so a
/// mark is good to about +-10 rows (1042: +-15).
const MARKS: [(u32, u32, &str); 10] = [
    (
        974,
        798,
        "steep drop 147 -> 123 over rows 784-800 at columns 460-490; ripples from 805",
    ),
    (
        982,
        790,
        "the light surface fades over 770-800; the ripple arcs start at about 800",
    ),
    (
        990,
        790,
        "white core to 770, a lighter zone to 790, where the oxide raft also ends",
    ),
    (
        998,
        775,
        "white patch to 765, light grey to 780; the oxide raft's lower edge at 778",
    ),
    (1006, 785, "white core to 775, floating oxide specks to 795"),
    (
        1014,
        785,
        "the white fades at 785 at columns 480-500; specks (floating?) to 815",
    ),
    (
        1022,
        790,
        "gradual fade over 770-800; the oxide raft's lower edge at 790",
    ),
    (
        1030,
        800,
        "the bright surface fades over 790-805 at columns 470-510; raft to 815",
    ),
    (
        1038,
        825,
        "white core to 780, then a light-grey surface with specks to 825-830",
    ),
    (
        1042,
        835,
        "white core to 790 only; a dim light-grey tail with specks and the raft to 835",
    ),
];

/// How far the found freeze row may lie from the mark, rows. The section is cut 2 mm behind the
/// freeze line (`run --behind`); at about 30-37 px per mm (the bead, about 6 mm wide, spans
/// about 220 columns; along the weld the view foreshortens, so a row is at least that much)
/// 20 rows are 0.5-0.7 mm: a quarter to a third of the 2 mm, so the section stays on solid
/// bead and near the freeze line, and twice the marks' own uncertainty.
const TOLERANCE_ROWS: i64 = 20;

/// Marked frames that must be within [`TOLERANCE_ROWS`]: all but one of the 10. The stage
/// finds the trailing edge of the pool's *bright* surface; where the pool's tail is dim (1042:
/// the mirror reflects the dark nozzle there, not the arc) it ends early (see docs/pool.md).
const WITHIN_AT_LEAST: usize = 9;

/// A gross miss (the electrode's tip or the arc taken for the pool lies 350-500 rows off).
const GROSS_ROWS: i64 = 50;

/// The data folder, or `None` (skipping, unless `WELDSTEREO_REQUIRE_DATA` is set).
fn data() -> Option<PathBuf> {
    let dir =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/real_weld/tig_al5083");
    if dir.is_dir() {
        return Some(dir);
    }
    assert!(
        std::env::var_os("WELDSTEREO_REQUIRE_DATA").is_none(),
        "WELDSTEREO_REQUIRE_DATA is set but {} is missing",
        dir.display()
    );
    eprintln!(
        "skipped: no real weld frames at {} (the shared data beside the project)",
        dir.display()
    );
    None
}

fn frame(dir: &std::path::Path, n: u32) -> Grey {
    let path = dir.join(format!("170904_frame_{n:05}.png"));
    image_io::read_grey(&path).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn freeze_rows_are_found_near_the_marks() {
    let Some(dir) = data() else { return };
    // The sensor's way: the levels of each frame come from the frames before it, each counted
    // and faded in turn (the first frame's from itself).
    let first = MARKS[0].0;
    let mut levels = Levels::default();
    let mut derived = levels_of([&frame(&dir, first)]);
    let mut within = 0;
    println!("frame  marked  found  error  pool level  glare");
    for n in first..=MARKS[MARKS.len() - 1].0 {
        let img = frame(&dir, n);
        if let Some(&(_, marked, why)) = MARKS.iter().find(|m| m.0 == n) {
            let found = find(&img, derived, &PoolSettings::default());
            let pool = found
                .pool
                .unwrap_or_else(|| panic!("frame {n}: no pool found"));
            let error = i64::from(pool.freeze_row()) - i64::from(marked);
            println!(
                "{n:>5}  {marked:>6}  {:>5}  {error:>+5}  {:>10}  {:>5}   ({why})",
                pool.freeze_row(),
                found.pool_level,
                found.glare_level
            );
            assert!(
                error.abs() <= GROSS_ROWS,
                "frame {n}: freeze row {} is {error:+} rows from the mark {marked}: {}",
                pool.freeze_row(),
                found.line()
            );
            // The pool lies below the electrode's tip (rows 300-420), around the bead's axis.
            assert!(pool.rows.0 > 430, "frame {n}: {}", found.line());
            assert!(
                (420.0..560.0).contains(&pool.column),
                "frame {n}: {}",
                found.line()
            );
            within += usize::from(error.abs() <= TOLERANCE_ROWS);
        }
        for row in img.pixels.chunks(img.width) {
            levels.push_row(row);
        }
        derived = levels.finish().or(derived);
    }
    assert!(
        within >= WITHIN_AT_LEAST,
        "{within} of {} frames within {TOLERANCE_ROWS} rows of the mark",
        MARKS.len()
    );
}

#[test]
fn the_pool_command_prints_one_line_and_draws_the_overlay() {
    let Some(dir) = data() else { return };
    let out = std::env::temp_dir().join(format!("ws-pool-{}.png", std::process::id()));
    let image = dir.join("170904_frame_00990.png");
    let o = Command::new(env!("CARGO_BIN_EXE_weldstereo"))
        .args(["pool", "--image"])
        .arg(&image)
        .arg("--levels-from")
        .arg(dir.join("170904_frame_00989.png"))
        .arg("--overlay")
        .arg(&out)
        .args(["--overlay-scale", "0.5"])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(text.lines().count(), 1, "{text}");
    assert!(text.contains(": freeze row 7"), "{text}");
    let overlay = image::open(&out).unwrap();
    assert_eq!((overlay.width(), overlay.height()), (400, 487));
    let _ = std::fs::remove_file(&out);
}

#[test]
fn a_bad_image_is_one_line_naming_the_file() {
    let dir = std::env::temp_dir().join(format!("ws-pool-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let text = dir.join("notes.png");
    std::fs::write(&text, "not an image").unwrap();
    for (args, says) in [
        (
            vec!["--image", "/nonexistent/view.png"],
            "/nonexistent/view.png: cannot open",
        ),
        (
            vec!["--image", text.to_str().unwrap()],
            "notes.png: not a readable",
        ),
        (
            vec!["--image", text.to_str().unwrap(), "--pool-level", "hot"],
            "--pool-level",
        ),
        (
            vec!["--image", text.to_str().unwrap(), "--overlay-scale", "2"],
            "--overlay-scale",
        ),
    ] {
        let o = Command::new(env!("CARGO_BIN_EXE_weldstereo"))
            .arg("pool")
            .args(&args)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert_eq!(err.lines().count(), 1, "{args:?}: {err}");
        assert!(err.contains(says), "{args:?}: {err}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
