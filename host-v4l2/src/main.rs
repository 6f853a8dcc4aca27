//! `weldstereo`: the command-line front end of the weldstereo host.

mod cli_calib;
mod cli_link;
mod cli_run;

use clap::{Args, CommandFactory, FromArgMatches, Parser, Subcommand, ValueEnum};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;
use weldstereo_core::aggregate::Aggregation;
use weldstereo_core::census::CensusConfig;
use weldstereo_core::disparity::Subpixel;
use weldstereo_core::profile::levels::Level;
use weldstereo_core::profile::Travel;
use weldstereo_core::StereoConfig;
use weldstereo_host::frame::{self, FrameMatcher};
use weldstereo_host::image_io::{self, Grey};
use weldstereo_host::pool::PoolSettings;
use weldstereo_host::{eval, pfm, rds, Error};

#[derive(Parser)]
#[command(
    name = "weldstereo",
    version,
    about = "In-process weld inspection by passive stereo"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Match a rectified stereo pair and write its disparity map.
    Disparity(DisparityArgs),
    /// Score a disparity map against ground truth (Middlebury bad-0.5/1/2, density, MAE).
    Eval(EvalArgs),
    /// Generate a random-dot stereo pair with known disparity, match it and score it.
    Demo(DemoArgs),
    /// Stereo calibration: show the rectification, export the remap table.
    #[command(subcommand)]
    Calib(cli_calib::CalibCommand),
    /// Rectify a raw stereo pair through the streaming core.
    Rectify(cli_calib::RectifyArgs),
    /// Render a synthetic weld session (raw stereo frames, calibration, ground truth).
    Synth(SynthArgs),
    /// Measure the weld bead over a session: lock on to the plate, match in its band, find the
    /// freeze line, measure the cross-section behind it.
    Run(Box<cli_run::RunArgs>),
    /// Compare a run's profiles.csv with a synthetic session's truth.csv.
    EvalProfiles(cli_run::EvalProfilesArgs),
    /// Find the pool and its freeze line on one grey view (the pool stage, at the grey levels
    /// the frame's histogram gives) and print the freeze row and the pool's extent.
    Pool(PoolArgs),
    /// List the V4L2 capture devices and the formats and sizes they offer.
    Devices,
    /// Receive profiles from a serial line (the far end of `run --uart`) as profiles.csv rows.
    Listen(cli_link::ListenArgs),
    /// Decode a UART capture or a candump log into profiles.csv rows.
    Decode(cli_link::DecodeArgs),
}

#[derive(Args)]
struct SynthArgs {
    /// Scene: a preset (bead-on-plate, fillet-lap, undercut, undersize-run) or a TOML file.
    #[arg(long, default_value = "bead-on-plate")]
    scene: String,
    /// Frames to render.
    #[arg(long, default_value_t = 30)]
    frames: usize,
    /// Output folder (left/, right/, calib.yml, timestamps.csv, truth.csv, scene.toml).
    #[arg(long)]
    out: PathBuf,
    /// Override the scene's random seed.
    #[arg(long)]
    seed: Option<u64>,
    /// Also write truth_disparity/NNNNNN.pfm: the true disparity of the rectified left view, px
    /// (`inf` where no surface is seen), on the rectification `run` uses.
    #[arg(long)]
    truth_disparity: bool,
}

#[derive(Clone, Copy, ValueEnum)]
enum BeadSide {
    Below,
    Above,
}

#[derive(Args)]
struct PoolArgs {
    /// The view (PNG, PGM or PPM; rectified, or raw with little distortion).
    #[arg(long)]
    image: PathBuf,
    /// Take the levels from these frames' histograms rather than from the image's own, the
    /// sensor's way: each counted in turn and faded (to 3/4) after it, the last the frame
    /// before the image. Repeat for more frames.
    #[arg(long, value_name = "FILE")]
    levels_from: Vec<PathBuf>,
    /// Grey level from which a pixel belongs to the pool: N (0..255) or `auto` (from the
    /// histogram).
    #[arg(long, default_value = "auto", value_parser = parse_level)]
    pool_level: Level,
    /// Grey level from which a pixel is glare (drawn only): N or `auto`.
    #[arg(long, default_value = "auto", value_parser = parse_level)]
    glare: Level,
    /// Pool pixels a row needs to be a pool row.
    #[arg(long, default_value_t = weldstereo_core::profile::section::SectionConfig::default().pool_min_px)]
    min_px: u32,
    /// The bead's side of the pool in the image (one view shows no heights to tell).
    #[arg(long, value_enum, default_value_t = BeadSide::Below)]
    bead: BeadSide,
    /// Write the view with the pool's pixels, its extent and the freeze row drawn over it (PNG).
    #[arg(long, value_name = "OUT.png")]
    overlay: Option<PathBuf>,
    /// Scale of the overlay, (0, 1].
    #[arg(long, default_value_t = 1.0)]
    overlay_scale: f32,
    /// Print JSON instead of the line.
    #[arg(long)]
    json: bool,
}

fn parse_level(text: &str) -> Result<Level, String> {
    text.parse::<Level>().map_err(|e| format!("`{text}`: {e}"))
}

#[derive(Clone, Copy, ValueEnum)]
enum Mode {
    Sgm,
    Local,
}

#[derive(Clone, Copy, ValueEnum)]
enum Fit {
    None,
    Parabolic,
    Equiangular,
}

#[derive(Args)]
struct MatchOptions {
    /// Smallest disparity searched, px.
    #[arg(long, default_value_t = 0)]
    min_disp: u16,
    /// Number of disparities searched.
    #[arg(long, default_value_t = 64)]
    num_disp: u16,
    /// Aggregation: semi-global (4 causal paths and the path from the right) or a local box sum.
    #[arg(long, value_enum, default_value_t = Mode::Sgm)]
    mode: Mode,
    /// Census window WxH (odd sides), e.g. 5x5, 7x7, 9x7 [default: 5x5 for sgm; 9x3
    /// centre-symmetric for local].
    #[arg(long)]
    census: Option<String>,
    /// Centre-symmetric census (compare mirrored pixel pairs) instead of comparing with the centre.
    #[arg(long)]
    census_symmetric: bool,
    /// Intensity term of the cost: min(|left - right| >> SHIFT, CAP) is added to the Hamming
    /// distance [default: shift 1].
    #[arg(long)]
    ad_shift: Option<u8>,
    /// Cap of the intensity term; 0 = census only [default: 8].
    #[arg(long)]
    ad_cap: Option<u8>,
    /// SGM penalty for a disparity change of one.
    #[arg(long)]
    p1: Option<u16>,
    /// SGM penalty for a larger disparity change.
    #[arg(long)]
    p2: Option<u16>,
    /// SGM intensity-adaptive P2 (0 = constant P2).
    #[arg(long)]
    gamma: Option<u8>,
    /// SGM's fifth path, from the right (a backward sweep over each row): on or off.
    #[arg(long)]
    from_right: Option<bool>,
    /// Local mode box WxH [default: 9x9].
    #[arg(long)]
    block: Option<String>,
    /// Uniqueness ratio, percent (0 disables).
    #[arg(long)]
    uniqueness: Option<u8>,
    /// Left-right tolerance, px (negative disables).
    #[arg(long, allow_hyphen_values = true)]
    lr_max_diff: Option<i32>,
    /// Subpixel fit.
    #[arg(long, value_enum)]
    subpixel: Option<Fit>,
    /// Disable the 3x3 median.
    #[arg(long)]
    no_median: bool,
    /// Give pixels the left-right check finds occluded the background's disparity beside them
    /// (default true); false leaves them invalid.
    #[arg(long)]
    fill_occlusions: Option<bool>,
}

#[derive(Args)]
struct DisparityArgs {
    /// Left image (PNG, PGM or PPM; 8 or 16 bit; grey or colour).
    #[arg(long)]
    left: PathBuf,
    /// Right image.
    #[arg(long)]
    right: PathBuf,
    #[command(flatten)]
    opts: MatchOptions,
    /// With --calib the images are raw camera frames, rectified row by row on the way in.
    #[command(flatten)]
    calib: cli_calib::CalibOptions,
    /// Disparity as PFM (float px, bottom row first, inf = invalid), as Middlebury writes it.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Disparity as 16-bit PNG, value = disparity x16, 0 = invalid.
    #[arg(long)]
    out_png: Option<PathBuf>,
    /// Colour-mapped preview PNG.
    #[arg(long)]
    preview: Option<PathBuf>,
    /// Run the matcher N times on the in-memory pair and report the median time.
    #[arg(long, default_value_t = 1)]
    repeat: u32,
    /// Write run statistics as JSON.
    #[arg(long)]
    stats_json: Option<PathBuf>,
}

#[derive(Args)]
struct EvalArgs {
    /// Disparity map to score (PFM).
    #[arg(long)]
    disp: PathBuf,
    /// Ground truth (PFM, inf = unknown).
    #[arg(long)]
    gt: PathBuf,
    /// Mask image (non-zero = included), e.g. Middlebury nonocc.png.
    #[arg(long)]
    mask: Option<PathBuf>,
    /// Print JSON instead of text.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
struct DemoArgs {
    /// Output folder for the generated pair, ground truth and results.
    #[arg(long, default_value = "weldstereo-demo")]
    out: PathBuf,
    /// Image width.
    #[arg(long, default_value_t = 320)]
    width: usize,
    /// Image height.
    #[arg(long, default_value_t = 240)]
    height: usize,
    /// Random seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
}

fn parse_window(field: &str, text: &str) -> Result<(u8, u8), Error> {
    let bad = || {
        Error(format!(
            "--{field}: expected WxH with odd sides, e.g. 9x7, got '{text}'"
        ))
    };
    let (w, h) = text.split_once(['x', 'X']).ok_or_else(bad)?;
    Ok((
        w.trim().parse().map_err(|_| bad())?,
        h.trim().parse().map_err(|_| bad())?,
    ))
}

fn config(width: usize, o: &MatchOptions) -> Result<StereoConfig, Error> {
    let mut cfg = match o.mode {
        Mode::Sgm => StereoConfig::new(width, o.num_disp),
        Mode::Local => StereoConfig::local(width, o.num_disp),
    };
    cfg.min_disparity = o.min_disp;
    if let Some(text) = &o.census {
        let (cw, ch) = parse_window("census", text)?;
        cfg.census = CensusConfig::new(cw, ch, o.census_symmetric);
    } else if o.census_symmetric {
        cfg.census.symmetric = true;
    }
    if let Some(shift) = o.ad_shift {
        cfg.intensity.shift = shift;
    }
    if let Some(cap) = o.ad_cap {
        cfg.intensity.cap = cap;
    }
    cfg.aggregation = match cfg.aggregation {
        Aggregation::Sgm {
            p1,
            p2,
            gamma,
            from_right,
        } => Aggregation::Sgm {
            p1: o.p1.unwrap_or(p1),
            p2: o.p2.unwrap_or(p2),
            gamma: o.gamma.unwrap_or(gamma),
            from_right: o.from_right.unwrap_or(from_right),
        },
        Aggregation::Local { width, height } => match &o.block {
            Some(text) => {
                let (bw, bh) = parse_window("block", text)?;
                Aggregation::Local {
                    width: bw,
                    height: bh,
                }
            }
            None => Aggregation::Local { width, height },
        },
    };
    if let Some(u) = o.uniqueness {
        cfg.uniqueness_percent = u;
    }
    if let Some(lr) = o.lr_max_diff {
        cfg.lr_max_diff = u16::try_from(lr).ok();
    }
    if let Some(fit) = o.subpixel {
        cfg.subpixel = match fit {
            Fit::None => Subpixel::None,
            Fit::Parabolic => Subpixel::Parabolic,
            Fit::Equiangular => Subpixel::Equiangular,
        };
    }
    cfg.median = !o.no_median;
    if let Some(fill) = o.fill_occlusions {
        cfg.fill_occlusions = fill;
    }
    cfg.validate()?;
    Ok(cfg)
}

#[derive(Serialize)]
struct Stats {
    width: usize,
    height: usize,
    min_disp: u16,
    num_disp: u16,
    mode: &'static str,
    census: String,
    repeat: u32,
    compute_ms_median: f64,
    compute_ms_min: f64,
    working_memory_bytes: usize,
    latency_rows: usize,
    density: f64,
    /// With `--calib`: the rectifier's memory; `compute_ms_*` then include rectification.
    #[serde(skip_serializing_if = "Option::is_none")]
    rectifier: Option<weldstereo_host::rectify::RectifierMemory>,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n == 0 {
        0.0
    } else if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    }
}

fn write_outputs(
    a: &DisparityArgs,
    cfg: &StereoConfig,
    img: &Grey,
    disp: &[u16],
) -> Result<(), Error> {
    if let Some(p) = &a.out {
        pfm::write(p, &frame::to_float(img.width, img.height, disp))?;
    }
    if let Some(p) = &a.out_png {
        image_io::write_png16(p, img.width, img.height, frame::to_png16(disp))?;
    }
    if let Some(p) = &a.preview {
        let rgb = frame::preview(disp, cfg.min_disparity, cfg.num_disparities);
        image_io::write_rgb(p, img.width, img.height, rgb)?;
    }
    Ok(())
}

fn disparity(a: &DisparityArgs) -> Result<(), Error> {
    if a.repeat == 0 {
        return Err(Error("--repeat: must be at least 1".into()));
    }
    let left = image_io::read_grey(&a.left)?;
    let right = image_io::read_grey(&a.right)?;
    if (left.width, left.height) != (right.width, right.height) {
        return Err(Error(format!(
            "{} is {}x{} but {} is {}x{}",
            a.left.display(),
            left.width,
            left.height,
            a.right.display(),
            right.width,
            right.height
        )));
    }
    let mut rectifier = if a.calib.given() {
        let (_, rect) = a.calib.rectifier()?;
        rect.check(&a.left, &left)?;
        rect.check(&a.right, &right)?;
        Some(rect)
    } else {
        None
    };
    let mut cfg = config(left.width, &a.opts)?;
    cfg.validity = rectifier.is_some();
    let mut matcher = FrameMatcher::new(cfg)?;
    let mut times = Vec::new();
    let mut disp = Vec::new();
    for _ in 0..a.repeat {
        let t = Instant::now();
        disp = match rectifier.as_mut() {
            Some(rect) => matcher.run_raw(rect, &left, &right)?,
            None => matcher.run(&left, &right)?,
        };
        times.push(t.elapsed().as_secs_f64() * 1e3);
    }
    write_outputs(a, &cfg, &left, &disp)?;
    let valid = disp
        .iter()
        .filter(|&&d| d != weldstereo_core::disparity::INVALID)
        .count();
    let stats = Stats {
        width: left.width,
        height: left.height,
        min_disp: cfg.min_disparity,
        num_disp: cfg.num_disparities,
        mode: match a.opts.mode {
            Mode::Sgm => "sgm",
            Mode::Local => "local",
        },
        census: format!(
            "{}x{}{}",
            cfg.census.width,
            cfg.census.height,
            if cfg.census.symmetric {
                " symmetric"
            } else {
                ""
            }
        ),
        repeat: a.repeat,
        compute_ms_min: times.iter().copied().fold(f64::INFINITY, f64::min),
        compute_ms_median: median(times),
        working_memory_bytes: matcher.working_memory_bytes(),
        latency_rows: cfg.latency_rows(),
        density: valid as f64 / disp.len().max(1) as f64,
        rectifier: rectifier.as_ref().map(|r| r.memory()),
    };
    println!(
        "{}x{} disparities {}..{} {}: {:.2} ms median of {}, working memory {} bytes, density {:.3}",
        stats.width,
        stats.height,
        stats.min_disp,
        u32::from(stats.min_disp) + u32::from(stats.num_disp),
        stats.mode,
        stats.compute_ms_median,
        stats.repeat,
        stats.working_memory_bytes,
        stats.density
    );
    if let Some(p) = &a.stats_json {
        let text = serde_json::to_string_pretty(&stats).map_err(|e| Error(e.to_string()))?;
        std::fs::write(p, text + "\n").map_err(|e| Error::file(p, format!("cannot write: {e}")))?;
    }
    Ok(())
}

fn print_eval(e: &eval::Evaluation, json: bool) -> Result<(), Error> {
    if json {
        println!(
            "{}",
            serde_json::to_string_pretty(e).map_err(|e| Error(e.to_string()))?
        );
        return Ok(());
    }
    let line = |name: &str, f: &eval::Figures| {
        println!(
            "{name:>6}: bad-0.5 {:.4}  bad-1 {:.4}  bad-2 {:.4}  density {:.4}  mae {:.3} px  ({} px)",
            f.bad_0_5, f.bad_1, f.bad_2, f.density, f.mae, f.pixels
        )
    };
    line("all", &e.all);
    if let Some(m) = &e.masked {
        line("mask", m);
    }
    Ok(())
}

fn run_eval(a: &EvalArgs) -> Result<(), Error> {
    let disp = pfm::read(&a.disp)?;
    let gt = pfm::read(&a.gt)?;
    let mask = match &a.mask {
        Some(p) => {
            let m = image_io::read_grey(p)?;
            if (m.width, m.height) != (gt.width, gt.height) {
                return Err(Error::file(
                    p,
                    format!(
                        "mask is {}x{}, ground truth is {}x{}",
                        m.width, m.height, gt.width, gt.height
                    ),
                ));
            }
            Some(m.pixels.iter().map(|&v| v != 0).collect::<Vec<_>>())
        }
        None => None,
    };
    if (disp.width, disp.height) != (gt.width, gt.height) {
        return Err(Error(format!(
            "{} is {}x{} but {} is {}x{}",
            a.disp.display(),
            disp.width,
            disp.height,
            a.gt.display(),
            gt.width,
            gt.height
        )));
    }
    let e = eval::evaluate(&disp, &gt, mask.as_deref())?;
    print_eval(&e, a.json)
}

fn create_dir(p: &Path) -> Result<(), Error> {
    std::fs::create_dir_all(p).map_err(|e| Error::file(p, format!("cannot create folder: {e}")))
}

fn demo(a: &DemoArgs) -> Result<(), Error> {
    if a.width < 64 || a.height < 16 {
        return Err(Error(
            "--width must be at least 64 and --height at least 16".into(),
        ));
    }
    create_dir(&a.out)?;
    let pair = rds::generate(a.width, a.height, 8, 8, a.seed);
    image_io::write_grey(&a.out.join("left.png"), &pair.left)?;
    image_io::write_grey(&a.out.join("right.png"), &pair.right)?;
    pfm::write(&a.out.join("gt_disp.pfm"), &pair.truth)?;
    let cfg = StereoConfig::new(a.width, 32);
    let mut matcher = FrameMatcher::new(cfg)?;
    let t = Instant::now();
    let disp = matcher.run(&pair.left, &pair.right)?;
    let ms = t.elapsed().as_secs_f64() * 1e3;
    pfm::write(
        &a.out.join("disp.pfm"),
        &frame::to_float(a.width, a.height, &disp),
    )?;
    let rgb = frame::preview(&disp, 0, 32);
    image_io::write_rgb(&a.out.join("preview.png"), a.width, a.height, rgb)?;
    let e = eval::evaluate(
        &frame::to_float(a.width, a.height, &disp),
        &pair.truth,
        None,
    )?;
    println!(
        "random-dot pair {}x{} (disparity 8 and 16 px) matched in {ms:.1} ms with {} bytes of working memory; outputs in {}",
        a.width,
        a.height,
        matcher.working_memory_bytes(),
        a.out.display()
    );
    print_eval(&e, false)
}

fn pool(a: &PoolArgs) -> Result<(), Error> {
    if !(a.overlay_scale > 0.0 && a.overlay_scale <= 1.0) {
        return Err(Error(format!(
            "--overlay-scale: {} is outside (0, 1]",
            a.overlay_scale
        )));
    }
    let img = image_io::read_grey(&a.image)?;
    let before = a
        .levels_from
        .iter()
        .map(|p| image_io::read_grey(p))
        .collect::<Result<Vec<_>, _>>()?;
    let derived = match before.is_empty() {
        true => weldstereo_host::pool::levels_of([&img]),
        false => weldstereo_host::pool::levels_of(&before),
    };
    let settings = PoolSettings {
        pool_level: a.pool_level,
        glare_level: a.glare,
        min_px: a.min_px,
        travel: match a.bead {
            BeadSide::Below => Travel::BeadBelow,
            BeadSide::Above => Travel::BeadAbove,
        },
    };
    let found = weldstereo_host::pool::find(&img, derived, &settings);
    if let Some(out) = &a.overlay {
        let rgb = weldstereo_host::pool::overlay(&img, &found);
        image_io::write_rgb_scaled(out, img.width, img.height, rgb, a.overlay_scale)?;
    }
    if a.json {
        let text = serde_json::to_string(&found.json()).map_err(|e| Error(e.to_string()))?;
        println!("{text}");
    } else {
        println!("{}: {}", a.image.display(), found.line());
    }
    Ok(())
}

fn synth(a: &SynthArgs) -> Result<(), Error> {
    if a.frames == 0 {
        return Err(Error("--frames: must be at least 1".into()));
    }
    let mut scene = weldstereo_host::synth::scene::Scene::load(&a.scene)?;
    if let Some(seed) = a.seed {
        scene.seed = seed;
    }
    create_dir(&a.out)?;
    let s = weldstereo_host::synth::write_session(&scene, a.frames, &a.out, a.truth_disparity)?;
    println!(
        "{} synthetic frames of `{}` in {} ({:.0} ms per frame)",
        s.frames,
        a.scene,
        a.out.display(),
        s.render_ms / s.frames as f64
    );
    Ok(())
}

#[cfg(feature = "v4l2")]
fn devices() -> Result<(), Error> {
    let found = weldstereo_host::camera::device::list();
    if found.is_empty() {
        println!("no V4L2 capture devices under /dev");
    }
    for line in found {
        println!("{line}");
    }
    Ok(())
}

#[cfg(not(feature = "v4l2"))]
fn devices() -> Result<(), Error> {
    Err(Error(
        "devices: this weldstereo was built without V4L2 cameras (build it with `--features \
         v4l2`, which needs libclang-dev)"
            .into(),
    ))
}

/// End quietly when the reader of stdout goes away (`... | head`), as command-line tools do,
/// instead of panicking in `println!`: Rust ignores SIGPIPE, so a write to a closed pipe fails.
fn quiet_on_closed_pipe() {
    // SAFETY: restores the default action of one signal, before any thread is started.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

fn main() -> ExitCode {
    quiet_on_closed_pipe();
    let parsed = Cli::command()
        .try_get_matches()
        .and_then(|m| Cli::from_arg_matches(&m).map(|cli| (cli, m)));
    let (cli, matches) = match parsed {
        Ok(both) => both,
        Err(e) if !e.use_stderr() => {
            // --help and --version.
            let _ = e.print();
            return ExitCode::SUCCESS;
        }
        Err(e) => {
            // One line: clap's first line names the argument and what is wrong.
            let text = e.to_string();
            let line = text.lines().next().unwrap_or("invalid arguments");
            eprintln!("weldstereo: {line} (see --help)");
            return ExitCode::from(2);
        }
    };
    let result = match &cli.command {
        Command::Disparity(a) => disparity(a),
        Command::Eval(a) => run_eval(a),
        Command::Demo(a) => demo(a),
        Command::Calib(c) => cli_calib::run(c, matches.subcommand_matches("calib")),
        Command::Rectify(a) => cli_calib::rectify(a),
        Command::Synth(a) => synth(a),
        Command::Run(a) => cli_run::run(a, matches.subcommand_matches("run")),
        Command::EvalProfiles(a) => cli_run::eval_profiles(a),
        Command::Pool(a) => pool(a),
        Command::Listen(a) => cli_link::listen(a),
        Command::Devices => devices(),
        Command::Decode(a) => cli_link::decode(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("weldstereo: error: {e}");
            ExitCode::from(2)
        }
    }
}
