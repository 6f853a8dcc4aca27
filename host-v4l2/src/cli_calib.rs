//! The calibration commands: `calib show`, `calib map`, `calib export`, `calib show-image`,
//! `rectify`, and the calibration options `disparity` shares.

use clap::{Args, Subcommand};
use serde::Serialize;
use std::io::Write;
use std::path::PathBuf;
use weldstereo_core::rectify::RemapTable;
use weldstereo_core::rectify::COORD_FRAC_BITS;
use weldstereo_core::sensor::image::{tag, SensorImage};
use weldstereo_core::sensor::SensorConfig;
use weldstereo_host::calib::{Calibration, LoadOptions, DEFAULT_GRID_LOG2};
use weldstereo_host::config::Config;
use weldstereo_host::image_io;
use weldstereo_host::rectify::{FrameRectifier, RectifierMemory, DEFAULT_MAX_RING_ROWS};
use weldstereo_host::synth::{scene::Scene, Rig};
use weldstereo_host::{sensor_image, Error};

#[derive(Args, Clone)]
pub struct CalibOptions {
    /// Stereo calibration, OpenCV FileStorage YAML (K1 D1 K2 D2 R T, or M1 D1 M2 D2 and
    /// R T [R1 R2 P1 P2 Q]); repeat to merge files, e.g. intrinsics.yml and extrinsics.yml.
    #[arg(long = "calib", value_name = "FILE")]
    pub calib: Vec<PathBuf>,
    /// Raw image size WxH, when the calibration does not give it.
    #[arg(long, value_name = "WxH")]
    pub image_size: Option<String>,
    /// Free scaling of the computed rectification: 0 keeps only valid pixels, 1 keeps every
    /// raw pixel (ignored when the files give R1 R2 P1 P2).
    #[arg(long, default_value_t = 0.0)]
    pub alpha: f64,
    /// Give each rectified view its own horizontal principal point instead of OpenCV's
    /// CALIB_ZERO_DISPARITY (keeps a toed-in rig's views centred).
    #[arg(long)]
    pub no_zero_disparity: bool,
    /// Remap grid step in px: a power of two from 4 to 64.
    #[arg(long, default_value_t = 1 << DEFAULT_GRID_LOG2)]
    pub grid_step: usize,
    /// Most raw rows one camera's ring buffer may hold.
    #[arg(long, default_value_t = DEFAULT_MAX_RING_ROWS)]
    pub max_ring_rows: usize,
}

impl CalibOptions {
    /// Whether any calibration file was given.
    pub fn given(&self) -> bool {
        !self.calib.is_empty()
    }

    /// Load the calibration; `--calib` is required.
    pub fn load(&self) -> Result<Calibration, Error> {
        if self.calib.is_empty() {
            return Err(Error("--calib: give at least one calibration file".into()));
        }
        if !(0.0..=1.0).contains(&self.alpha) {
            return Err(Error(format!("--alpha: {} is not within 0..1", self.alpha)));
        }
        let image_size = match &self.image_size {
            Some(text) => Some(parse_size(text)?),
            None => None,
        };
        Calibration::load(
            &self.calib,
            LoadOptions {
                image_size,
                alpha: self.alpha,
                zero_disparity: !self.no_zero_disparity,
            },
        )
    }

    /// The grid step as `log2`.
    pub fn grid_log2(&self) -> Result<u8, Error> {
        grid_log2(self.grid_step)
    }

    /// Load the calibration and build its rectifier.
    pub fn rectifier(&self) -> Result<(Calibration, FrameRectifier), Error> {
        let cal = self.load()?;
        let rect = FrameRectifier::new(&cal, self.grid_log2()?, self.max_ring_rows)?;
        Ok((cal, rect))
    }
}

/// `--grid-step` as `log2`.
fn grid_log2(s: usize) -> Result<u8, Error> {
    if !s.is_power_of_two() || !(4..=64).contains(&s) {
        return Err(Error(format!(
            "--grid-step: {s} is not a power of two from 4 to 64"
        )));
    }
    Ok(s.trailing_zeros() as u8)
}

fn parse_size(text: &str) -> Result<(usize, usize), Error> {
    let bad = || Error(format!("--image-size: `{text}` is not WxH, e.g. 640x480"));
    let (w, h) = text.split_once('x').ok_or_else(bad)?;
    let (w, h) = (w.parse().map_err(|_| bad())?, h.parse().map_err(|_| bad())?);
    if w < 2 || h < 2 {
        return Err(bad());
    }
    Ok((w, h))
}

#[derive(Subcommand)]
pub enum CalibCommand {
    /// Print the rectification and the numbers derived from it.
    Show(ShowArgs),
    /// Write the remap table as the core applies it: rectified pixel -> raw source pixel.
    Map(MapArgs),
    /// Write the sensor image a board reads at boot (docs/sensor-image.md): the geometry, both
    /// remap tables, the band matcher's settings, the weld settings and the spec, as `run`
    /// would use them.
    Export(ExportArgs),
    /// Check a sensor image and print what it holds.
    ShowImage(ShowImageArgs),
}

#[derive(Args)]
pub struct ExportArgs {
    /// A sensor configuration file (as `run --config`): `camera.calib` or `camera.source`, and
    /// the `[weld]` keys; the options below win over it when given.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Stereo calibration, OpenCV FileStorage YAML; repeat to merge files. Rectified as `run`
    /// rectifies (each view its own principal point).
    #[arg(long = "calib", value_name = "FILE")]
    calib: Vec<PathBuf>,
    /// The synthetic weld camera's rig (`run --source mock:PRESET`; PRESET a scene preset or
    /// file, default bead-on-plate): the default without a calibration.
    #[arg(
        long,
        value_name = "PRESET",
        num_args = 0..=1,
        require_equals = true,
        default_missing_value = "bead-on-plate",
        conflicts_with = "calib"
    )]
    mock: Option<String>,
    /// Raw image size WxH, when the calibration does not give it.
    #[arg(long, value_name = "WxH")]
    image_size: Option<String>,
    /// Free scaling of a computed rectification: 0 keeps only valid pixels, 1 every raw pixel.
    #[arg(long, default_value_t = 0.0)]
    alpha: f64,
    /// Remap grid step in px: a power of two from 4 to 64.
    #[arg(long, default_value_t = 1 << DEFAULT_GRID_LOG2)]
    grid_step: usize,
    #[command(flatten)]
    weld: crate::cli_run::WeldArgs,
    /// As `run --whole`: the sensor matches every frame whole, not only the window of rows the
    /// next section needs.
    #[arg(long)]
    whole: bool,
    /// The board's frames come with their positions along the weld (as a recording's
    /// `position_mm` column gives `run`), which place the profiles.
    #[arg(long)]
    positions: bool,
    /// The sensor image to write.
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
}

#[derive(Args)]
pub struct ShowImageArgs {
    /// A sensor image (`calib export --out`).
    file: PathBuf,
}

#[derive(Args)]
pub struct ShowArgs {
    #[command(flatten)]
    calib: CalibOptions,
    /// Working distance (calibration unit, usually mm) to give the expected disparity for.
    #[arg(long)]
    distance: Option<f64>,
    /// Print JSON (R1 R2 P1 P2 Q as row-major nested arrays).
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
pub struct MapArgs {
    #[command(flatten)]
    calib: CalibOptions,
    /// Sample every STEP px.
    #[arg(long, default_value_t = 16)]
    step: usize,
    /// CSV output: u,v,left_src_x,left_src_y,right_src_x,right_src_y.
    #[arg(long)]
    out: PathBuf,
}

#[derive(Args)]
pub struct RectifyArgs {
    #[command(flatten)]
    calib: CalibOptions,
    /// Raw left image.
    #[arg(long)]
    left: PathBuf,
    /// Raw right image.
    #[arg(long)]
    right: PathBuf,
    /// Rectified left image (PNG).
    #[arg(long)]
    out_left: PathBuf,
    /// Rectified right image (PNG).
    #[arg(long)]
    out_right: PathBuf,
}

#[derive(Serialize)]
struct Show {
    files: Vec<String>,
    rectification: &'static str,
    image_width: usize,
    image_height: usize,
    baseline: f64,
    focal_px: f64,
    vertical_fov_deg: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    distance: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    disparity_at_distance_px: Option<f64>,
    remap: RectifierMemory,
    #[serde(rename = "R1")]
    r1: Vec<Vec<f64>>,
    #[serde(rename = "R2")]
    r2: Vec<Vec<f64>>,
    #[serde(rename = "P1")]
    p1: Vec<Vec<f64>>,
    #[serde(rename = "P2")]
    p2: Vec<Vec<f64>>,
    #[serde(rename = "Q")]
    q: Vec<Vec<f64>>,
}

fn rows<const R: usize, const C: usize>(m: &nalgebra::SMatrix<f64, R, C>) -> Vec<Vec<f64>> {
    (0..R)
        .map(|r| (0..C).map(|c| m[(r, c)]).collect())
        .collect()
}

/// `m`: the `calib` command's matches (for `--config`: which options the command line gave).
pub fn run(cmd: &CalibCommand, m: Option<&clap::ArgMatches>) -> Result<(), Error> {
    match cmd {
        CalibCommand::Show(a) => show(a),
        CalibCommand::Map(a) => map(a),
        CalibCommand::Export(a) => export(a, m.and_then(|m| m.subcommand_matches("export"))),
        CalibCommand::ShowImage(a) => show_image(a),
    }
}

fn show(a: &ShowArgs) -> Result<(), Error> {
    if let Some(z) = a.distance {
        if !(z.is_finite() && z > 0.0) {
            return Err(Error(format!("--distance: {z} is not a positive distance")));
        }
    }
    let (cal, rect) = a.calib.rectifier()?;
    let r = &cal.rect;
    let s = Show {
        files: cal.files.iter().map(|p| p.display().to_string()).collect(),
        rectification: if cal.rect_given {
            "from file"
        } else {
            "computed (Bouguet)"
        },
        image_width: cal.width,
        image_height: cal.height,
        baseline: r.baseline(),
        focal_px: r.focal(),
        vertical_fov_deg: r.vertical_fov_deg(cal.height),
        distance: a.distance,
        disparity_at_distance_px: a.distance.map(|z| r.disparity_at(z)),
        remap: rect.memory(),
        r1: rows(&r.r1),
        r2: rows(&r.r2),
        p1: rows(&r.p1),
        p2: rows(&r.p2),
        q: rows(&r.q),
    };
    if a.json {
        let text = serde_json::to_string_pretty(&s).map_err(|e| Error(e.to_string()))?;
        println!("{text}");
        return Ok(());
    }
    println!(
        "calibration: {} (rectification {})",
        s.files.join(" + "),
        s.rectification
    );
    println!("raw image: {}x{} px", s.image_width, s.image_height);
    println!("baseline: {:.4} (calibration unit, usually mm)", s.baseline);
    println!("rectified focal length: {:.3} px", s.focal_px);
    println!("vertical field of view: {:.2} deg", s.vertical_fov_deg);
    if let (Some(z), Some(d)) = (s.distance, s.disparity_at_distance_px) {
        println!("disparity at distance {z}: {d:.2} px");
    }
    let m = &s.remap;
    println!(
        "remap: grid {} px, table {} B per camera; rings {} + {} raw rows ({} B); rectifier {} B working memory, {} B with tables",
        m.grid_step, m.table_bytes, m.ring_rows_left, m.ring_rows_right, m.ring_bytes,
        m.working_memory_bytes, m.total_bytes
    );
    for (name, m) in [
        ("R1", &s.r1),
        ("R2", &s.r2),
        ("P1", &s.p1),
        ("P2", &s.p2),
        ("Q", &s.q),
    ] {
        println!("{name}:");
        for row in m {
            let cells: Vec<String> = row.iter().map(|v| format!("{v:>16.9}")).collect();
            println!("  {}", cells.join(" "));
        }
    }
    Ok(())
}

fn map(a: &MapArgs) -> Result<(), Error> {
    if a.step == 0 {
        return Err(Error("--step: must be at least 1".into()));
    }
    let (cal, rect) = a.calib.rectifier()?;
    let tables = [rect.table(0)?, rect.table(1)?];
    let scale = f64::from(1u32 << COORD_FRAC_BITS);
    let file = std::fs::File::create(&a.out)
        .map_err(|e| Error::file(&a.out, format!("cannot create: {e}")))?;
    let mut out = std::io::BufWriter::new(file);
    let mut text = String::from("u,v,left_src_x,left_src_y,right_src_x,right_src_y\n");
    for v in (0..cal.height).step_by(a.step) {
        for u in (0..cal.width).step_by(a.step) {
            text.push_str(&format!("{u},{v}"));
            for t in &tables {
                let (x, y) = t.source(u, v).unwrap_or((0, 0));
                text.push_str(&format!(
                    ",{:.4},{:.4}",
                    f64::from(x) / scale,
                    f64::from(y) / scale
                ));
            }
            text.push('\n');
        }
    }
    out.write_all(text.as_bytes())
        .and_then(|_| out.flush())
        .map_err(|e| Error::file(&a.out, format!("cannot write: {e}")))?;
    println!(
        "remap table (grid {} px) sampled every {} px: {}",
        rect.memory().grid_step,
        a.step,
        a.out.display()
    );
    Ok(())
}

pub fn rectify(a: &RectifyArgs) -> Result<(), Error> {
    let (_, mut rect) = a.calib.rectifier()?;
    let left = image_io::read_grey(&a.left)?;
    let right = image_io::read_grey(&a.right)?;
    rect.check(&a.left, &left)?;
    rect.check(&a.right, &right)?;
    let out = rect.rectify(&left, &right)?;
    image_io::write_grey(&a.out_left, &out.left)?;
    image_io::write_grey(&a.out_right, &out.right)?;
    let n = out.left_valid.len().max(1) as f64;
    let valid = |v: &[u8]| v.iter().filter(|x| **x != 0).count() as f64 / n;
    println!(
        "rectified {}x{}: valid pixels left {:.3}, right {:.3}; {} B rectifier memory with tables",
        out.left.width,
        out.left.height,
        valid(&out.left_valid),
        valid(&out.right_valid),
        rect.memory().total_bytes
    );
    Ok(())
}

/// Where `calib export` takes its calibration from.
enum CalibFrom {
    Files(Vec<PathBuf>),
    Mock(String),
}

/// The calibration `calib export` uses, as `run` would: `--calib`, `--mock`, the config
/// file's `camera.calib` or `camera.source`, else the mock.
fn export_calibration(
    a: &ExportArgs,
    config: Option<(&std::path::Path, &Config)>,
) -> Result<(Calibration, Option<f64>), Error> {
    let from = if !a.calib.is_empty() {
        CalibFrom::Files(a.calib.clone())
    } else if let Some(preset) = &a.mock {
        CalibFrom::Mock(preset.clone())
    } else if let Some(calib) = config.and_then(|(_, c)| c.camera.calib.clone()) {
        CalibFrom::Files(vec![calib])
    } else {
        match config.and_then(|(p, c)| c.camera.source.as_deref().map(|s| (p, s))) {
            None | Some((_, "mock")) => CalibFrom::Mock("bead-on-plate".into()),
            Some((path, source)) => {
                if let Some(preset) = source.strip_prefix("mock:") {
                    CalibFrom::Mock(preset.into())
                } else if let Some(dir) = source.strip_prefix("frames:") {
                    CalibFrom::Files(vec![PathBuf::from(dir).join("calib.yml")])
                } else {
                    return Err(Error::file(
                        path,
                        format!(
                            "camera.source `{source}`: give the rig's calibration \
                             (camera.calib or --calib)"
                        ),
                    ));
                }
            }
        }
    };
    if !(0.0..=1.0).contains(&a.alpha) {
        return Err(Error(format!("--alpha: {} is not within 0..1", a.alpha)));
    }
    let opts = LoadOptions {
        image_size: a.image_size.as_deref().map(parse_size).transpose()?,
        alpha: a.alpha,
        zero_disparity: false,
    };
    match from {
        CalibFrom::Files(files) => Ok((Calibration::load(&files, opts)?, None)),
        CalibFrom::Mock(preset) => {
            let scene = Scene::load(&preset).map_err(|e| match e.0.strip_prefix("--scene: ") {
                Some(why) => Error(format!("--mock: {why}")),
                None => e,
            })?;
            let dir = std::env::temp_dir().join(format!(
                "weldstereo-export-{}-{}",
                std::process::id(),
                std::time::SystemTime::now()
                    .duration_since(std::time::UNIX_EPOCH)
                    .map_or(0, |d| d.subsec_nanos())
            ));
            std::fs::create_dir_all(&dir)
                .map_err(|e| Error::file(&dir, format!("cannot create folder: {e}")))?;
            let rig = Rig::new(&scene, &dir);
            let _ = std::fs::remove_dir_all(&dir);
            Ok((rig?.calib, Some(scene.travel_mm_s)))
        }
    }
}

fn export(a: &ExportArgs, m: Option<&clap::ArgMatches>) -> Result<(), Error> {
    let config = a.config.as_ref().map(|p| Config::load(p)).transpose()?;
    let mut weld = a.weld.clone();
    if let (Some(c), Some(m)) = (&config, m) {
        weld.merge(m, &c.weld);
    }
    let file = a.config.as_deref().zip(config.as_ref());
    let (cal, mock_travel) = export_calibration(a, file)?;
    if let Some((path, c)) = file {
        if let Some((w, h)) = c.size().filter(|s| *s != (cal.width, cal.height)) {
            return Err(Error::file(
                path,
                format!(
                    "camera.width x height {w}x{h}: the calibration is {}x{}",
                    cal.width, cal.height
                ),
            ));
        }
    }
    let grid_log2 = grid_log2(a.grid_step)?;
    let settings = weld.settings()?;
    let travel = weld.travel_mm_s()?.or(mock_travel);
    let spec = weld.spec()?;
    let settings =
        crate::cli_run::sensor_settings(settings, spec.as_ref(), travel, a.whole, a.positions);
    let bytes = sensor_image::build(&cal, grid_log2, &settings)?;
    std::fs::write(&a.out, &bytes)
        .map_err(|e| Error::file(&a.out, format!("cannot write: {e}")))?;
    let img = SensorImage::parse(&bytes).map_err(|e| Error::file(&a.out, e))?;
    let g = img.geometry();
    println!(
        "sensor image: {} ({} B, format {}.{}, CRC-32 {:#010x}): {}x{} raw, {}x{} rectified, grid {} px, tables 2 x {} B{}",
        a.out.display(),
        bytes.len(),
        img.version().0,
        img.version().1,
        img.checksum(),
        g.raw_width,
        g.raw_height,
        g.shape.width,
        g.shape.height,
        g.shape.step(),
        2 * g.shape.entries(),
        if img.spec().is_some() { ", with spec" } else { "" }
    );
    Ok(())
}

fn show_image(a: &ShowImageArgs) -> Result<(), Error> {
    let bytes =
        std::fs::read(&a.file).map_err(|e| Error::file(&a.file, format!("cannot read: {e}")))?;
    let img = SensorImage::parse(&bytes).map_err(|e| Error::file(&a.file, e))?;
    let (major, minor) = img.version();
    let mut out = String::new();
    let mut line = |text: String| {
        out.push_str(&text);
        out.push('\n');
    };
    line(format!(
        "sensor image: {} ({} B, format {major}.{minor}, CRC-32 {:#010x})",
        a.file.display(),
        img.bytes().len(),
        img.checksum()
    ));
    if bytes.len() > img.bytes().len() {
        line(format!(
            "  {} bytes after the image, ignored",
            bytes.len() - img.bytes().len()
        ));
    }
    for s in img.sections() {
        let name = tag::name(s.tag).unwrap_or("unknown, skipped");
        line(format!(
            "section {:#06x} {name}: offset {}, {} B",
            s.tag,
            s.offset,
            s.payload.len()
        ));
    }
    let g = img.geometry();
    line(format!("raw image: {}x{} px", g.raw_width, g.raw_height));
    line(format!(
        "rectified: {}x{} px, remap grid {} px ({}x{} nodes, {} entries per table)",
        g.shape.width,
        g.shape.height,
        g.shape.step(),
        g.shape.cols(),
        g.shape.rows(),
        g.shape.entries()
    ));
    line(format!(
        "focal length: {:.3} px, baseline: {:.4} mm",
        g.focal_px, g.baseline_mm
    ));
    line(format!(
        "camera (rectified left): f {:.3} px, principal point ({:.3}, {:.3}) px",
        g.camera.f, g.camera.cx, g.camera.cy
    ));
    line("Q:".into());
    for row in &g.q {
        let cells: Vec<String> = row.iter().map(|v| format!("{v:>16.9}")).collect();
        line(format!("  {}", cells.join(" ")));
    }
    let n = g.shape.entries();
    let (mut left, mut right) = (vec![0i16; n], vec![0i16; n]);
    let parts = img
        .parts(&mut left, &mut right)
        .map_err(|e| Error::file(&a.file, e))?;
    for (name, t) in [("left", parts.left_table), ("right", parts.right_table)] {
        let px = |v: i16| f64::from(v) / 64.0;
        let (lo, hi) = t
            .iter()
            .fold((i16::MAX, i16::MIN), |(lo, hi), &v| (lo.min(v), hi.max(v)));
        line(format!(
            "{name} table: offsets {:.3} to {:.3} px",
            px(lo),
            px(hi)
        ));
    }
    let m = img.matcher();
    line(format!("matcher: {m:?}"));
    line(format!("weld: {:?}", img.weld()));
    match img.spec() {
        Some(s) => line(format!("spec: {:?}, placed: {}", s.source, s.placed)),
        None => line("spec: none".into()),
    }
    // What a board does next: the weld sensor's configuration (an image it cannot take is an
    // error) and its memory at the core's default memory settings (the board's to change).
    let cfg = SensorConfig::from_image(&img).map_err(|e| Error::file(&a.file, e))?;
    let tables = (
        RemapTable::new(g.shape, &left)?,
        RemapTable::new(g.shape, &right)?,
    );
    match cfg.memory(&tables.0, &tables.1) {
        Ok(memory) => line(format!(
            "weld sensor: arena {} B, {} section points (max_disparities {}, band_columns {}, store_rows {}, sample_rows {})",
            memory.arena_words() * 8,
            cfg.section_points(),
            cfg.max_disparities,
            cfg.tracking_columns(),
            cfg.store_rows,
            cfg.sample_rows
        )),
        Err(e) => line(format!(
            "weld sensor at the default memory settings (max_disparities {}): {e}",
            cfg.max_disparities
        )),
    }
    print!("{out}");
    Ok(())
}
