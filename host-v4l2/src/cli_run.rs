//! `run`: the weld pipeline over a recorded or synthetic session; `eval-profiles`: its measures
//! against the truth.

use clap::Args;
use serde::Serialize;
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use weldstereo_core::profile::levels::Level;
use weldstereo_core::profile::section::{SectionConfig, SectionPoint};
use weldstereo_core::profile::smooth::Smoother;
use weldstereo_core::quality::{
    Joint, Judgement, Rule, Rules, Spec, SpecError, SpecSource, Standard, Verdict, WeldJudge,
};
use weldstereo_core::sensor::{FrameKind, Report, WeldSensor, WORKING_RANGE_MM};
use weldstereo_core::wire::{Profile, Status};
use weldstereo_host::calib::{Calibration, LoadOptions};
use weldstereo_host::camera::live::{expect_size, Camera, Stereo};
use weldstereo_host::config::{merge, Config};
use weldstereo_host::image_io::{self, Grey};
use weldstereo_host::link::{self, columns, toe_side};
use weldstereo_host::pfm::{self, FloatImage};
use weldstereo_host::queue::{Queue, WhenFull};
use weldstereo_host::report;
use weldstereo_host::rows_file::{Fed, RowsWriter};
use weldstereo_host::synth::{render, scene::Scene, truth, world::World, Rig};
use weldstereo_host::weld::{
    self, Band, FrameResult, LastFrame, ProfileSettings, SensorParts, SMOOTH_FRAMES,
};
use weldstereo_host::Error;

#[derive(Args, Clone)]
pub struct RunArgs {
    /// A sensor configuration file (TOML, see README): defaults for the options below, which
    /// win over it when given. `weldstereo-sim --config` reads the same file.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// `frames:DIR` (DIR/left/*.png, DIR/right/*.png, DIR/calib.yml, optional
    /// DIR/timestamps.csv) or `mock[:PRESET]`, the synthetic weld camera.
    #[arg(long, default_value = "mock")]
    source: String,
    /// Calibration (default: DIR/calib.yml for frames; the mock's own rig).
    #[arg(long)]
    calib: Option<PathBuf>,
    /// Output folder: profiles.csv, profiles.jsonl, summary.json.
    #[arg(long)]
    out: PathBuf,
    /// Frames the mock renders (recorded sessions: at most this many, default all).
    #[arg(long)]
    frames: Option<usize>,
    /// The mock's random seed (default: the preset's).
    #[arg(long)]
    seed: Option<u64>,
    #[command(flatten)]
    pub(crate) weld: WeldArgs,
    /// Run the weld sensor from a sensor image (`calib export --out FILE`), as a board boots
    /// it: the image's configuration and remap tables, not the calibration's and the weld
    /// options'. The weld options are then the image's (given, they are refused; a `--config`
    /// file's `[weld]` keys are ignored) and its raw size must be the source's.
    #[arg(
        long,
        value_name = "FILE",
        conflicts_with_all = [
            "behind", "slab", "smooth", "band_below", "band_above", "spec", "travel_mm_s",
            "pool_level", "glare", "whole",
        ]
    )]
    sensor: Option<PathBuf>,
    /// Per-frame files to write too: disparity (OUT/disparity/NNNNNN.pfm, px, inf = none),
    /// cloud (OUT/cloud/NNNNNN.ply, mm), rectified (OUT/rectified/{left,right}/NNNNNN.png).
    #[arg(long, value_enum, value_delimiter = ',')]
    save: Vec<Save>,
    /// Match every frame whole, not only the window of rows the next section needs.
    #[arg(long)]
    whole: bool,
    /// Measure from these disparity maps instead of the matcher's: DIR/NNNNNN.pfm for the
    /// session's frame NNNNNN (px on the rectification `run` uses, inf = none), such as `synth
    /// --truth-disparity` writes, or another matcher's. Lock-on and the pool still use the views.
    #[arg(long, value_name = "DIR")]
    disparity: Option<PathBuf>,
    /// Also write the raw rows the sensor is fed, with each frame's stamp, to this file: the
    /// firmware replays it on a board under QEMU (docs/firmware.md). Not with `--disparity`.
    #[arg(long, value_name = "FILE", conflicts_with = "disparity")]
    rows_out: Option<PathBuf>,
    /// V4L2 (`--source v4l2:A,B` or `v4l2-sbs:A`): the pixel format (GREY, Y10, Y16, YUYV;
    /// default the first of these the device offers at the calibration's size).
    #[arg(long, value_name = "FOURCC")]
    format: Option<String>,
    /// V4L2: the frame rate to ask for.
    #[arg(long)]
    fps: Option<u32>,
    /// V4L2: manual exposure, µs (turns auto exposure off: the arc would drive it).
    #[arg(long, value_name = "US")]
    exposure_us: Option<f64>,
    /// V4L2: manual gain (turns auto gain off).
    #[arg(long)]
    gain: Option<i64>,
    /// V4L2: more controls, NAME=VALUE,... (brightness, contrast, gamma, ... or a hex id).
    #[arg(long, default_value = "")]
    controls: String,
    /// V4L2: 10- and 16-bit samples to 8 bits: `scale` (the top 8 bits) or `shift:N` (bits
    /// N..N+8, saturating: detail in the darker bead under a bright pool).
    #[arg(long, default_value = "scale")]
    depth: String,
    /// V4L2, two devices: the largest difference of the two sensors' timestamps in a pair, µs.
    #[arg(long, default_value_t = 2_000)]
    max_skew_us: u64,
    /// Deliver a recording's frames at their capture times (timestamps.csv; else the mock's
    /// rate or 30 fps), as a live camera would: the stages run on their own threads and a
    /// stage that falls behind drops the oldest frame (counted in summary.json).
    #[arg(long)]
    pace: bool,
    #[command(flatten)]
    link: crate::cli_link::LinkArgs,
}

/// The weld's options, which `run` and `calib export` share (with the `[weld]` keys of a
/// `--config` file).
#[derive(Args, Clone, Debug)]
pub(crate) struct WeldArgs {
    /// Distance of the cross-section behind the freeze line, mm. 2 by default: nearer, the
    /// pool's glare halo still spoils the toes and undercut on the mock (see README).
    #[arg(long, default_value_t = 2.0)]
    pub(crate) behind: f32,
    /// Thickness along the weld of the slab of 3D points that makes each cross-section, mm:
    /// thicker averages more of the matcher's noise away, thinner resolves shorter defects.
    #[arg(long, default_value_t = 1.0)]
    pub(crate) slab: f32,
    /// Frames each reported measure is the median of (this frame and the ones before it; 1 =
    /// each frame's own). The default 5 is 1 mm of weld at 30 fps and 6 mm/s, the slab's
    /// thickness: about slab x fps / travel speed suits other rigs. profiles.jsonl keeps each
    /// frame's own measures as `raw`.
    #[arg(long, default_value_t = SMOOTH_FRAMES)]
    pub(crate) smooth: usize,
    /// Depth below the plate that band matching searches, mm (undercut, plate wobble).
    #[arg(long, default_value_t = 1.5)]
    pub(crate) band_below: f64,
    /// Height above the plate that band matching searches, mm: the tallest bead expected. Each
    /// side also has 6 px of disparity for the plate's fit (2.6 mm at the mock's 175 mm), and a
    /// lap joint's band reaches 2 mm above its upper plate whatever this says. A narrower band
    /// matches faster (README: what 5 mm changed on the mock).
    #[arg(long, default_value_t = 8.0)]
    pub(crate) band_above: f64,
    /// Judge each profile against a standard for a plate thickness in mm: `iso5817:B|C|D:T`
    /// (ISO 5817 quality level) or `aws-d1.1:T` (statically loaded, undercut), or a spec file
    /// (TOML: `standard`, `width_mm`/`height_mm`/`leg_mm`/`throat_mm` = { nominal, minus, plus },
    /// `undercut_max_mm`, `toe_angle_min_deg`). Fills the
    /// `verdict` column (pass, fail, unmeasured) and adds each violated rule to `flags`, as
    /// RULE+EXCESS (mm or deg beyond the limit).
    #[arg(long)]
    pub(crate) spec: Option<String>,
    /// Travel speed, mm/s: places each profile along the weld (time since the first frame
    /// times the speed) for `summary.json`'s stretches. Default: the mock's scene speed; none
    /// for recorded sessions (stretches then give frames only). A `position_mm` column in a
    /// recording's timestamps.csv places its frames instead.
    #[arg(long)]
    pub(crate) travel_mm_s: Option<f64>,
    /// Grey level from which a rectified pixel belongs to the pool: N (0..255), or `auto`: each
    /// frame's from the histogram of the frames before (200 until one has).
    #[arg(long, default_value = "auto", value_parser = parse_level)]
    pub(crate) pool_level: Level,
    /// Grey level from which a pixel is glare, which lock-on and the matcher ignore: N, or
    /// `auto`: a clipping spike's level less 5 in the frames before (250 until one has), 255
    /// when nothing clips.
    #[arg(long, default_value = "auto", value_parser = parse_level)]
    pub(crate) glare: Level,
}

/// `run --sensor FILE`'s image: its bytes and the sensor configuration it gives.
struct SensorImageFile {
    path: PathBuf,
    bytes: Vec<u8>,
    cfg: weldstereo_core::sensor::SensorConfig,
}

impl SensorImageFile {
    /// The sensor's parts from the image, as a board builds them.
    fn parts(&self) -> Result<SensorParts, Error> {
        SensorParts::from_image(&self.bytes).map_err(|e| Error::file(&self.path, e))
    }
}

/// With `--sensor FILE`: the image, and `a` with the weld options the image's (for the
/// reports: the mock's truth behind the freeze line, the summary's smoothing and spec).
fn with_sensor_image(mut a: RunArgs) -> Result<(RunArgs, Option<SensorImageFile>), Error> {
    let Some(path) = a.sensor.clone() else {
        return Ok((a, None));
    };
    let bytes =
        std::fs::read(&path).map_err(|e| Error::file(&path, format!("cannot read: {e}")))?;
    let img = SensorImageFile {
        cfg: *SensorParts::from_image(&bytes)
            .map_err(|e| Error::file(&path, e))?
            .config(),
        path,
        bytes,
    };
    let c = &img.cfg;
    let w = &mut a.weld;
    w.behind = c.section.behind_mm;
    w.slab = c.section.slab_mm;
    w.smooth = c.smooth_frames;
    w.band_below = f64::from(c.band.below_mm);
    w.band_above = f64::from(c.band.above_mm);
    w.pool_level = c.pool_level;
    w.glare = c.glare_level;
    w.travel_mm_s = c.travel_mm_s;
    w.spec = c.spec.map(|s| match s.standard {
        Some(std) if SpecSource::standard(std) == s => std.to_string(),
        _ => format!("{} (sensor image)", img.path.display()),
    });
    a.whole = !c.tracking;
    Ok((a, Some(img)))
}

/// The settings `run` hands the weld sensor and `calib export` writes into a sensor image: the
/// weld options' `settings`, the spec, the travel speed, tracking unless `whole`, and whether
/// the frames come with positions.
pub(crate) fn sensor_settings(
    settings: ProfileSettings,
    spec: Option<&SpecArg>,
    travel_mm_s: Option<f64>,
    whole: bool,
    positions: bool,
) -> ProfileSettings {
    ProfileSettings {
        tracking: !whole,
        spec: spec.map(|s| s.source),
        travel_mm_s,
        positions,
        ..settings
    }
}

/// `auto` or a grey level, for `--pool-level` and `--glare`.
fn parse_level(text: &str) -> Result<Level, String> {
    text.parse::<Level>().map_err(|e| format!("`{text}`: {e}"))
}

impl WeldArgs {
    /// The `[weld]` keys of a configuration file where the command line (`m`) gave none.
    pub(crate) fn merge(&mut self, m: &clap::ArgMatches, weld: &weldstereo_host::config::Weld) {
        let some = |v: Option<&String>| v.map(|v| Some(v.clone()));
        merge(m, "spec", &mut self.spec, some(weld.spec.as_ref()).as_ref());
        merge(
            m,
            "travel_mm_s",
            &mut self.travel_mm_s,
            weld.travel_mm_s.map(Some).as_ref(),
        );
        merge(m, "behind", &mut self.behind, weld.behind_mm.as_ref());
        merge(m, "slab", &mut self.slab, weld.slab_mm.as_ref());
        merge(m, "smooth", &mut self.smooth, weld.smooth_frames.as_ref());
        merge(
            m,
            "band_below",
            &mut self.band_below,
            weld.band_below_mm.as_ref(),
        );
        merge(
            m,
            "band_above",
            &mut self.band_above,
            weld.band_above_mm.as_ref(),
        );
        merge(
            m,
            "pool_level",
            &mut self.pool_level,
            weld.pool_level.as_ref(),
        );
        merge(m, "glare", &mut self.glare, weld.glare.as_ref());
    }

    /// The profile stage's settings, each option checked and named when out of range.
    pub(crate) fn settings(&self) -> Result<ProfileSettings, Error> {
        if !(self.behind.is_finite() && (0.0..=20.0).contains(&self.behind)) {
            return Err(Error(format!(
                "--behind: {} mm is outside 0..20",
                self.behind
            )));
        }
        if !(self.slab.is_finite() && self.slab > 0.0 && self.slab <= 10.0) {
            return Err(Error(format!(
                "--slab: {} mm is outside (0, 10]",
                self.slab
            )));
        }
        // The core's own check, before the lock-on, naming the option.
        Smoother::new(self.smooth).map_err(|e| Error(format!("--smooth: {e}")))?;
        if !(self.band_below.is_finite() && (0.0..=20.0).contains(&self.band_below)) {
            return Err(Error(format!(
                "--band-below: {} mm is outside 0..20",
                self.band_below
            )));
        }
        if !(self.band_above.is_finite() && self.band_above > 0.0 && self.band_above <= 50.0) {
            return Err(Error(format!(
                "--band-above: {} mm is outside (0, 50]",
                self.band_above
            )));
        }
        Ok(ProfileSettings {
            section: SectionConfig {
                behind_mm: self.behind,
                slab_mm: self.slab,
                ..SectionConfig::default()
            },
            band: Band {
                below_mm: self.band_below,
                above_mm: self.band_above,
                ..Band::default()
            },
            smooth_frames: self.smooth,
            pool_level: self.pool_level,
            glare_level: self.glare,
            ..ProfileSettings::default()
        })
    }

    /// `--travel-mm-s`, checked.
    pub(crate) fn travel_mm_s(&self) -> Result<Option<f64>, Error> {
        match self.travel_mm_s {
            Some(v) if !(v.is_finite() && v > 0.0) => {
                Err(Error(format!("--travel-mm-s: {v} is not a positive speed")))
            }
            v => Ok(v),
        }
    }

    /// `--spec`, parsed, with a thickness the standard refuses refused before the joint is
    /// known.
    pub(crate) fn spec(&self) -> Result<Option<SpecArg>, Error> {
        let spec = self.spec.as_deref().map(SpecArg::parse).transpose()?;
        if let Some(s) = &spec {
            s.rules(Joint::Butt, false)?;
        }
        Ok(spec)
    }
}

/// A run of consecutive profiles with the same verdict other than pass.
#[derive(Serialize)]
struct Stretch {
    verdict: &'static str,
    rules: Vec<&'static str>,
    from_frame: usize,
    to_frame: usize,
    from_mm: Option<f64>,
    to_mm: Option<f64>,
}

/// The worst finding of the weld: the largest excess relative to its limit.
#[derive(Serialize)]
struct Worst {
    rule: &'static str,
    by: f32,
    unit: &'static str,
    limit: f32,
    frame: usize,
    at_mm: Option<f64>,
}

/// The whole weld judged: fail if any profile fails, else unmeasured if any went unmeasured.
#[derive(Serialize)]
struct WeldVerdict {
    verdict: &'static str,
    worst: Option<Worst>,
    /// Profiles each rule failed.
    rule_failures: std::collections::BTreeMap<&'static str, usize>,
    stretches: Vec<Stretch>,
    /// Stretches merged into the last listed one for want of room (0 normally).
    stretches_merged: u32,
    /// With a nominal leg under AWS D1.1: the share of the weld's length undersized within the
    /// allowed underrun (at most 10 %).
    #[serde(skip_serializing_if = "Option::is_none")]
    undersized: Option<UndersizedShare>,
}

/// How much of the weld was undersized within the allowed underrun.
#[derive(Serialize)]
struct UndersizedShare {
    /// Percent of the weld's length (of its profiles, when they are not placed).
    percent: f64,
    /// Undersized length, mm (when the profiles are placed).
    length_mm: Option<f64>,
    allowed_percent: f64,
}

/// Stretches `summary.json` keeps; beyond them the core merges new ones into the last.
const STRETCHES: usize = 256;

/// `summary.json`'s view of the core's whole-weld judge.
fn weld_verdict(weld: &WeldJudge<STRETCHES>) -> WeldVerdict {
    let mm = |v: Option<f32>| v.map(f64::from);
    let worst = weld.worst().map(|w| Worst {
        rule: w.finding.rule.name(),
        by: w.finding.by,
        unit: w.finding.rule.unit(),
        limit: w.finding.limit,
        frame: w.profile as usize,
        at_mm: mm(w.at),
    });
    let rule_failures = Rule::ALL
        .into_iter()
        .filter(|r| weld.failures(*r) > 0)
        .map(|r| (r.name(), weld.failures(r) as usize))
        .collect();
    let stretches = weld
        .stretches()
        .iter()
        .map(|t| Stretch {
            verdict: t.verdict.name(),
            rules: t.rules.iter().map(|r| r.name()).collect(),
            from_frame: t.first as usize,
            to_frame: t.last as usize,
            from_mm: mm(t.from),
            to_mm: mm(t.to),
        })
        .collect();
    let undersized = weld.undersized().map(|u| UndersizedShare {
        percent: f64::from(u.percent),
        length_mm: u.placed.then_some(f64::from(u.length)),
        allowed_percent: f64::from(u.allowed),
    });
    WeldVerdict {
        verdict: weld.verdict().name(),
        worst,
        rule_failures,
        stretches,
        stretches_merged: weld.merged(),
        undersized,
    }
}

/// The `--spec` argument: a spec as written, and the file it came from.
#[derive(Clone, Debug)]
pub(crate) struct SpecArg {
    pub(crate) source: SpecSource,
    file: Option<PathBuf>,
}

impl SpecArg {
    /// A spec file, or a standard as `iso5817:B|C|D:T` / `aws-d1.1:T`.
    fn parse(text: &str) -> Result<Self, Error> {
        let path = Path::new(text);
        if path.is_file() {
            return Ok(Self {
                source: load_spec_file(path)?,
                file: Some(path.to_path_buf()),
            });
        }
        let standard: Standard = text.parse().map_err(|e| {
            let why = match e {
                SpecError::Standard => "expected iso5817:B|C|D:T, aws-d1.1:T (T the plate \
                                        thickness, mm) or a spec file"
                    .to_string(),
                e => e.to_string(),
            };
            Error(format!("--spec: `{text}`: {why}"))
        })?;
        Ok(Self {
            source: SpecSource::standard(standard),
            file: None,
        })
    }

    /// The rules for `joint`; `placed` when profiles have their place along the weld.
    pub(crate) fn rules(&self, joint: Joint, placed: bool) -> Result<Rules<LENGTH_SPANS>, Error> {
        Rules::new(&self.source, joint, placed).map_err(|e| match &self.file {
            Some(path) => Error::file(path, e.to_string()),
            None => Error(format!("--spec: {e}")),
        })
    }
}

/// Over-limit spans each rule over the weld's length keeps (merged beyond, towards failing).
const LENGTH_SPANS: usize = 64;

/// A spec file (TOML), with the core's [`SpecSource`] fields as keys.
fn load_spec_file(path: &Path) -> Result<SpecSource, Error> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| Error::file(path, format!("cannot read: {e}")))?;
    let source: SpecSource = toml::from_str(&text).map_err(|e| {
        let msg = e
            .message()
            .lines()
            .next()
            .unwrap_or("invalid TOML")
            .to_string();
        Error::file(path, msg)
    })?;
    source
        .check()
        .map_err(|e| Error::file(path, e.to_string()))?;
    Ok(source)
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
enum Save {
    Disparity,
    Cloud,
    Rectified,
}

/// Frame `f`'s disparities from `--disparity` (NaN = none), checked against the image size.
fn given_disparity(
    a: &RunArgs,
    f: usize,
    &(w, h): &(usize, usize),
) -> Result<Option<Vec<f32>>, Error> {
    let Some(dir) = &a.disparity else {
        return Ok(None);
    };
    let path = dir.join(format!("{f:06}.pfm"));
    let img = weldstereo_host::pfm::read(&path)?;
    if (img.width, img.height) != (w, h) {
        return Err(Error::file(
            &path,
            format!(
                "{}x{} disparities for {w}x{h} rectified views",
                img.width, img.height
            ),
        ));
    }
    let finite = |d: f32| if d.is_finite() { d } else { f32::NAN };
    Ok(Some(img.values.into_iter().map(finite).collect()))
}

/// Write the per-frame files `--save` asks for, from the frame matched whole in the sensor's band.
fn save_frame(
    a: &RunArgs,
    f: usize,
    sensor: &WeldSensor<'_>,
    last: &LastFrame,
    w: usize,
) -> Result<(), Error> {
    let h = last.disparity.len() / w.max(1);
    let name = format!("{f:06}");
    let file = |sub: &str, ext: &str| -> Result<PathBuf, Error> {
        let d = a.out.join(sub);
        std::fs::create_dir_all(&d)
            .map_err(|e| Error::file(&d, format!("cannot create folder: {e}")))?;
        Ok(d.join(format!("{name}.{ext}")))
    };
    for what in &a.save {
        match what {
            Save::Disparity => {
                let values = last
                    .disparity
                    .iter()
                    .map(|d| if d.is_finite() { *d } else { f32::INFINITY })
                    .collect();
                let img = FloatImage {
                    width: w,
                    height: h,
                    values,
                };
                pfm::write(&file("disparity", "pfm")?, &img)?;
            }
            Save::Cloud => {
                let p = file("cloud", "ply")?;
                std::fs::write(&p, weld::cloud_ply(sensor, last)?)
                    .map_err(|e| Error::file(&p, format!("cannot write: {e}")))?;
            }
            Save::Rectified => {
                for (sub, px) in [
                    ("rectified/left", &last.left),
                    ("rectified/right", &last.right),
                ] {
                    let img = Grey {
                        width: w,
                        height: h,
                        pixels: px.clone(),
                    };
                    image_io::write_grey(&file(sub, "png")?, &img)?;
                }
            }
        }
    }
    Ok(())
}

enum Source {
    Frames {
        pairs: Vec<(PathBuf, PathBuf)>,
        stamps: Vec<Stamp>,
    },
    Mock {
        scene: Box<Scene>,
        rig: Box<Rig>,
        frames: usize,
    },
    /// Live V4L2 cameras: frames until Ctrl-C (or `--frames`).
    Live {
        cams: Box<std::sync::Mutex<Stereo<Box<dyn Camera>>>>,
        frames: usize,
        size: (usize, usize),
    },
}

const MOCK_FRAMES: usize = 20;

impl Source {
    /// The mock's travel speed, mm/s (a recording does not know its own).
    fn travel_mm_s(&self) -> Option<f64> {
        match self {
            Source::Mock { scene, .. } => Some(scene.travel_mm_s),
            Source::Frames { .. } | Source::Live { .. } => None,
        }
    }

    /// The mock's frame rate (a recording's comes from its timestamps).
    fn fps(&self) -> Option<f64> {
        match self {
            Source::Mock { scene, .. } => Some(scene.fps),
            Source::Frames { .. } | Source::Live { .. } => None,
        }
    }

    fn open(a: &RunArgs) -> Result<(Self, Calibration), Error> {
        let opts = LoadOptions {
            zero_disparity: false,
            ..LoadOptions::default()
        };
        if let Some(rest) = a.source.strip_prefix("frames:") {
            let dir = PathBuf::from(rest);
            let list = |side: &str| -> Result<Vec<PathBuf>, Error> {
                let d = dir.join(side);
                let mut v: Vec<PathBuf> = std::fs::read_dir(&d)
                    .map_err(|e| Error::file(&d, e))?
                    .filter_map(|e| e.ok().map(|e| e.path()))
                    .filter(|p| p.extension().is_some_and(|x| x.eq_ignore_ascii_case("png")))
                    .collect();
                v.sort();
                Ok(v)
            };
            let (l, r) = (list("left")?, list("right")?);
            if l.len() != r.len() || l.is_empty() {
                return Err(Error(format!(
                    "{}: {} left and {} right PNG frames; they must pair up",
                    dir.display(),
                    l.len(),
                    r.len()
                )));
            }
            let mut pairs: Vec<_> = l.into_iter().zip(r).collect();
            if let Some(n) = a.frames {
                pairs.truncate(n);
            }
            let stamps = read_stamps(&dir.join("timestamps.csv"), pairs.len())?;
            let calib = a.calib.clone().unwrap_or_else(|| dir.join("calib.yml"));
            let cal = Calibration::load(&[calib], opts)?;
            return Ok((Source::Frames { pairs, stamps }, cal));
        }
        if let Some(live) = open_live(a, opts)? {
            return Ok(live);
        }
        let preset = match a.source.as_str() {
            "mock" => "bead-on-plate",
            s => s.strip_prefix("mock:").ok_or_else(|| {
                Error(format!(
                    "--source: `{s}` is not frames:DIR, mock, mock:PRESET, v4l2:LEFT,RIGHT or v4l2-sbs:DEVICE"
                ))
            })?,
        };
        let mut scene = Scene::load(preset)?;
        if let Some(seed) = a.seed {
            scene.seed = seed;
        }
        if let Some(c) = &a.calib {
            scene.rig.calib = c.display().to_string();
        }
        let rig = Rig::new(&scene, &a.out)?;
        let cal = Calibration::load(&[a.out.join("calib.yml")], opts)?;
        let frames = a.frames.unwrap_or(MOCK_FRAMES);
        if frames == 0 {
            return Err(Error("--frames: must be at least 1".into()));
        }
        Ok((
            Source::Mock {
                scene: Box::new(scene),
                rig: Box::new(rig),
                frames,
            },
            cal,
        ))
    }

    fn len(&self) -> usize {
        match self {
            Source::Frames { pairs, .. } => pairs.len(),
            Source::Mock { frames, .. } | Source::Live { frames, .. } => *frames,
        }
    }

    /// Frame `f`'s place along the weld from `timestamps.csv`'s `position_mm` column, mm.
    fn position_mm(&self, f: usize) -> Option<f64> {
        match self {
            Source::Frames { stamps, .. } => stamps.get(f).and_then(|s| s.position_mm),
            Source::Mock { .. } | Source::Live { .. } => None,
        }
    }

    /// Frame `f`: the pair, its time stamp, and (mock) its truth row.
    fn frame(
        &self,
        f: usize,
        behind: f32,
    ) -> Result<(Grey, Grey, Option<u64>, Option<truth::Truth>), Error> {
        match self {
            Source::Frames { pairs, stamps } => {
                let (l, r) = &pairs[f];
                Ok((
                    image_io::read_grey(l)?,
                    image_io::read_grey(r)?,
                    stamps.get(f).and_then(|s| s.us),
                    None,
                ))
            }
            Source::Mock { scene, rig, .. } => {
                let time = f as f64 / scene.fps;
                let world = World::new(scene, scene.travel_mm_s * time);
                let rig = rig.at(scene, time);
                let l = render::render(scene, &world, &rig.left, time, f as u64, 0);
                let r = render::render(scene, &world, &rig.right, time, f as u64, 1);
                let us = (time * 1e6).round() as u64;
                let t = truth::row(scene, &world, &rig, f, us, f64::from(behind));
                Ok((l, r, Some(us), Some(t)))
            }
            Source::Live { cams, size, .. } => {
                let mut cams = cams.lock().unwrap_or_else(|e| e.into_inner());
                let g = cams
                    .grab(stop_on_ctrl_c())
                    .ok_or_else(|| Error("stopped while the camera was away".into()))?;
                let (l, r) = g.frames?;
                let (l, r) = (expect_size(l, *size)?, expect_size(r, *size)?);
                Ok((l, r, Some(g.t_us), None))
            }
        }
    }

    /// A live camera (frames come at its own rate; none are read ahead).
    fn is_live(&self) -> bool {
        matches!(self, Source::Live { .. })
    }

    /// Frames dropped by the camera pairing (two devices).
    fn unmatched(&self) -> usize {
        match self {
            Source::Live { cams, .. } => cams.lock().map_or(0, |c| c.unmatched()),
            _ => 0,
        }
    }

    /// Whether any frame has a recorded position along the weld.
    fn has_positions(&self) -> bool {
        match self {
            Source::Frames { stamps, .. } => stamps.iter().any(|s| s.position_mm.is_some()),
            _ => false,
        }
    }
}

/// `--source v4l2:LEFT,RIGHT` or `v4l2-sbs:DEVICE`, with `--calib` (the size comes from it).
fn open_live(a: &RunArgs, opts: LoadOptions) -> Result<Option<(Source, Calibration)>, Error> {
    let (paths, sbs): (Vec<&str>, bool) = if let Some(rest) = a.source.strip_prefix("v4l2:") {
        (rest.split(',').collect(), false)
    } else if let Some(rest) = a.source.strip_prefix("v4l2-sbs:") {
        (vec![rest], true)
    } else {
        return Ok(None);
    };
    if paths.len() != if sbs { 1 } else { 2 } || paths.iter().any(|p| p.is_empty()) {
        return Err(Error(format!(
            "--source: `{}` is not v4l2:LEFT,RIGHT or v4l2-sbs:DEVICE",
            a.source
        )));
    }
    let calib = a.calib.clone().ok_or_else(|| {
        Error("--source v4l2: needs --calib FILE (the rig's stereo calibration)".into())
    })?;
    let cal = Calibration::load(&[calib], opts)?;
    let size = (cal.width, cal.height);
    let stereo = open_cameras(a, &paths, sbs, size)?;
    let source = Source::Live {
        cams: Box::new(std::sync::Mutex::new(stereo)),
        frames: a.frames.unwrap_or(usize::MAX),
        size,
    };
    Ok(Some((source, cal)))
}

#[cfg(not(feature = "v4l2"))]
fn open_cameras(
    _a: &RunArgs,
    _paths: &[&str],
    _sbs: bool,
    _size: (usize, usize),
) -> Result<Stereo<Box<dyn Camera>>, Error> {
    Err(Error(
        "--source v4l2: this weldstereo was built without V4L2 cameras (build it with \
         `--features v4l2`, which needs libclang-dev)"
            .into(),
    ))
}

/// The cameras of a live source, each reopened with back-off when lost.
#[cfg(feature = "v4l2")]
fn open_cameras(
    a: &RunArgs,
    paths: &[&str],
    sbs: bool,
    size: (usize, usize),
) -> Result<Stereo<Box<dyn Camera>>, Error> {
    use weldstereo_host::camera::controls::settings;
    use weldstereo_host::camera::device::{Settings, V4l2Camera};
    use weldstereo_host::camera::format::{Depth, PixelFormat};
    use weldstereo_host::camera::live::Reconnecting;
    use weldstereo_host::camera::negotiate::Want;
    use weldstereo_host::camera::pair::Pairer;
    let format = a
        .format
        .as_deref()
        .map(|f| {
            let code: [u8; 4] = format!("{f:<4}").as_bytes().try_into().unwrap_or([0; 4]);
            PixelFormat::from_fourcc(code)
                .ok_or_else(|| Error(format!("--format: `{f}` is not GREY, Y10, Y16 or YUYV")))
        })
        .transpose()?;
    let depth = match a.depth.as_str() {
        "scale" => Depth::Scale,
        d => d
            .strip_prefix("shift:")
            .and_then(|n| n.parse().ok())
            .filter(|n| *n <= 8)
            .map(Depth::Shift)
            .ok_or_else(|| Error(format!("--depth: `{d}` is not scale or shift:0..8")))?,
    };
    let width = if sbs { 2 * size.0 } else { size.0 };
    let settings = Settings {
        want: Want {
            width: width as u32,
            height: size.1 as u32,
            format,
        },
        fps: a.fps,
        controls: settings(a.exposure_us, a.gain, &a.controls)?,
        depth,
    };
    let camera = |path: &str| {
        let (path, s) = (PathBuf::from(path), settings.clone());
        Reconnecting::new(Box::new(move || {
            V4l2Camera::open(&path, &s).map(|c| Box::new(c) as Box<dyn Camera>)
        }))
    };
    Ok(if sbs {
        Stereo::SideBySide(camera(paths[0])?)
    } else {
        Stereo::Two {
            left: camera(paths[0])?,
            right: camera(paths[1])?,
            pairer: Pairer::new(a.max_skew_us),
        }
    })
}

/// A recorded frame's time stamp and, when `timestamps.csv` has a `position_mm` column, its
/// place along the weld (the robot's, mm).
#[derive(Clone, Copy, Debug, Default)]
struct Stamp {
    us: Option<u64>,
    position_mm: Option<f64>,
}

/// `timestamps.csv`: `frame,timestamp_us` and optionally `position_mm`, by its header.
fn read_stamps(path: &Path, n: usize) -> Result<Vec<Stamp>, Error> {
    let mut out = vec![Stamp::default(); n];
    let Ok(text) = std::fs::read_to_string(path) else {
        return Ok(out);
    };
    let header: Vec<&str> = text
        .lines()
        .next()
        .unwrap_or("")
        .split(',')
        .map(str::trim)
        .collect();
    let position = header.iter().position(|c| *c == "position_mm");
    for (i, line) in text.lines().enumerate().skip(1) {
        let cols: Vec<&str> = line.split(',').map(str::trim).collect();
        let (Some(f), Some(t)) = (cols.first(), cols.get(1)) else {
            return Err(Error::file(
                path,
                format!("line {}: expected frame,timestamp_us", i + 1),
            ));
        };
        let f: usize = f
            .parse()
            .map_err(|_| Error::file(path, format!("line {}: bad frame `{f}`", i + 1)))?;
        let t: u64 = t
            .parse()
            .map_err(|_| Error::file(path, format!("line {}: bad timestamp `{t}`", i + 1)))?;
        let p =
            match position.map(|k| cols.get(k).copied().unwrap_or("")) {
                None | Some("") => None,
                Some(p) => Some(p.parse::<f64>().ok().filter(|p| p.is_finite()).ok_or_else(
                    || Error::file(path, format!("line {}: bad position_mm `{p}`", i + 1)),
                )?),
            };
        if let Some(slot) = out.get_mut(f) {
            *slot = Stamp {
                us: Some(t),
                position_mm: p,
            };
        }
    }
    Ok(out)
}

fn opt(v: Option<f32>, digits: usize) -> String {
    match v {
        Some(x) if x.is_finite() => format!("{x:.digits$}"),
        _ => String::new(),
    }
}

fn measures_row(frame: usize, joint: &str, r: &FrameResult) -> String {
    let f = r.fillet.as_ref();
    let (len, wid) = (r.pool_mm.map(|p| p.0), r.pool_mm.map(|p| p.1));
    [
        frame.to_string(),
        joint.to_string(),
        opt(f.map(|m| m.throat), 4),
        opt(f.map(|m| m.convexity), 4),
        r.pool.map_or(String::new(), |p| p.length_px().to_string()),
        r.pool.map_or(String::new(), |p| p.width_px.to_string()),
        opt(len, 3),
        opt(wid, 3),
    ]
    .join(",")
}

/// What `report.html` needs, gathered frame by frame: every profile's measures, the worst
/// profile's and a few typical cross-sections, and the first frame's rectified view.
struct ReportPages {
    rows: Vec<report::Row>,
    typical: [usize; 3],
    sections: Vec<report::Section>,
    worst: Option<(f32, report::Section)>,
    snapshot: Option<report::Snapshot>,
    limits: report::Limits,
}

impl ReportPages {
    fn new(frames: usize, spec: Option<&Spec>) -> Self {
        let limits = spec.map_or_else(report::Limits::default, |s| report::Limits {
            width: s.width.or(s.legs).map(|b| (b.min, b.max)),
            height_min: s.height.or(s.legs).map(|b| b.min),
            toe_min: s.toe_angle_min,
            undercut_max: s.undercut_max,
        });
        Self {
            rows: Vec::with_capacity(frames.min(1 << 16)),
            typical: [frames / 4, frames / 2, frames * 3 / 4],
            sections: Vec::new(),
            worst: None,
            snapshot: None,
            limits,
        }
    }

    fn add(
        &mut self,
        frame: usize,
        at_mm: Option<f64>,
        r: &FrameResult,
        judged: Option<&Judgement>,
        spec: Option<&Spec>,
    ) {
        let values = columns(r);
        let height_max = spec.and_then(|s| {
            let band = s.height.or(s.legs).map(|b| b.max);
            let growing = s.excess_metal.zip(values).map(|(g, v)| g.at(v[0]));
            match (band, growing) {
                (Some(a), Some(b)) => Some(a.min(b)),
                (a, b) => a.or(b),
            }
        });
        self.rows.push(report::Row {
            frame,
            at_mm,
            values,
            verdict: judged.map(|j| j.verdict.name()),
            height_max,
        });
        let Some(section) = section_of(frame, r) else {
            return;
        };
        if self.typical.contains(&frame) {
            self.sections.push(report::Section {
                why: "typical",
                ..section.clone()
            });
        }
        let severity = judged
            .iter()
            .flat_map(|j| j.findings.iter().map(|f| f.severity()))
            .fold(0.0f32, f32::max);
        if severity > 0.0 && self.worst.as_ref().is_none_or(|w| severity > w.0) {
            self.worst = Some((
                severity,
                report::Section {
                    why: "worst",
                    ..section
                },
            ));
        }
    }

    fn snapshot(&mut self, frame: usize, r: &FrameResult, last: &LastFrame, size: (usize, usize)) {
        if last.left.len() == size.0 * size.1 {
            self.snapshot = Some(report::Snapshot {
                frame,
                width: size.0,
                height: size.1,
                pixels: last.left.clone(),
                freeze_row: r.pool.map(|p| p.freeze_row()),
                profile_row: r.profile_row,
            });
        }
    }

    fn finish(self, a: &RunArgs, joint: &'static str, s: &Summary) -> report::Report {
        let mut sections: Vec<report::Section> = self.worst.into_iter().map(|w| w.1).collect();
        sections.extend(self.sections);
        let weld = s.weld.as_ref();
        let worst = weld.and_then(|w| w.worst.as_ref()).map(|w| {
            let at = w
                .at_mm
                .map_or(String::new(), |m| format!(", {m:.1} mm along the weld"));
            format!(
                "{} by {:.2} {} (limit {:.2} {}) at frame {}{at}",
                w.rule, w.by, w.unit, w.limit, w.unit, w.frame
            )
        });
        let stretches = weld.map_or_else(Vec::new, |w| {
            w.stretches
                .iter()
                .map(|t| (t.verdict, t.from_frame, t.to_frame, t.rules.join(", ")))
                .collect()
        });
        let fps = (s.process_ms_median > 0.0).then(|| 1e3 / s.process_ms_median);
        let unmeasured = s.frames - s.measured;
        let stats = [
            ("frames", s.frames.to_string()),
            ("profiles measured", s.measured.to_string()),
            (
                "unmeasured",
                format!(
                    "{unmeasured} ({:.1} %)",
                    100.0 * unmeasured as f64 / s.frames.max(1) as f64
                ),
            ),
            ("flagged", s.flagged.to_string()),
            (
                "processing per frame (median)",
                format!(
                    "{:.1} ms ({})",
                    s.process_ms_median,
                    fps.map_or("-".into(), |f| format!("{f:.0} fps"))
                ),
            ),
            (
                "frames matched whole / in a row window",
                format!(
                    "{} / {}",
                    s.frames_matched_whole, s.frames_matched_in_window
                ),
            ),
            ("band disparities", s.band_disparities.to_string()),
            (
                "disparity per mm of height",
                s.px_per_mm_height
                    .map_or("-".into(), |r| format!("{r:.2} px")),
            ),
            ("working memory", format!("{} B", s.working_memory_bytes)),
        ];
        let mut stats: Vec<(String, String)> =
            stats.into_iter().map(|(k, v)| (k.to_string(), v)).collect();
        if let Some(u) = weld.and_then(|w| w.undersized.as_ref()) {
            let length = u
                .length_mm
                .map_or(String::new(), |l| format!(", {l:.1} mm"));
            stats.push((
                "undersized within the underrun (AWS: at most 10 % of the length)".into(),
                format!("{:.1} %{length}", u.percent),
            ));
        }
        if let Some(w) = weld.filter(|w| w.stretches_merged > 0) {
            stats.push((
                "stretches merged into the last listed".into(),
                w.stretches_merged.to_string(),
            ));
        }
        report::Report {
            source: a.source.clone(),
            joint,
            spec: a.weld.spec.clone(),
            verdict: weld.map(|w| w.verdict),
            worst,
            stretches,
            limits: self.limits,
            rows: self.rows,
            sections,
            snapshot: self.snapshot,
            stats,
        }
    }
}

/// The cross-section of a measured frame, for the report.
fn section_of(frame: usize, r: &FrameResult) -> Option<report::Section> {
    let (toes, height, undercut) = if let Some(m) = &r.measures {
        (m.toes, m.height, m.undercut)
    } else {
        let m = r.fillet.as_ref()?;
        (
            (m.toe, m.edge),
            m.leg_upper,
            toe_side(m, m.undercut, f32::NAN),
        )
    };
    Some(report::Section {
        frame,
        why: "",
        points: r.points.clone(),
        toes,
        height,
        undercut,
    })
}

#[derive(Serialize)]
struct Summary {
    /// The `--config` file the run's defaults came from.
    #[serde(skip_serializing_if = "Option::is_none")]
    config: Option<PathBuf>,
    joint: &'static str,
    frames: usize,
    measured: usize,
    flagged: usize,
    width_mm_mean: Option<f64>,
    height_mm_mean: Option<f64>,
    /// Frames each reported measure is the median of (`--smooth`).
    smooth_frames: usize,
    band_disparities: u16,
    /// Disparity per mm of height on the plate at the image centre, px.
    px_per_mm_height: Option<f64>,
    plate_disparity_plane: [f32; 3],
    /// All of the core weld sensor's memory: its arena and its point buffer, bytes.
    working_memory_bytes: usize,
    /// The section's share: the row store, the waiting rows, the samples, the bins and the
    /// points, bytes.
    section_memory_bytes: usize,
    /// The core weld sensor's memory per stage, bytes.
    sensor_memory: SensorMemory,
    /// Section points beyond the points buffer, not measured (0 unless a rig shows sections
    /// far denser than the presets').
    section_points_dropped: usize,
    /// Rows of whole frames' sections that the rings of rows did not keep (0 unless a rig
    /// shows sections far longer in rows than its geometry predicts).
    section_rows_unkept: usize,
    process_ms_median: f64,
    /// Frames the sensor spent searching for the plate (at the start and on relocks).
    frames_locking: usize,
    frames_matched_whole: usize,
    frames_matched_in_window: usize,
    window_rows_mean: Option<f64>,
    window_columns_mean: Option<f64>,
    window_misses: usize,
    relocks: usize,
    /// With `--spec`: the spec and how many profiles passed, failed, went unmeasured.
    #[serde(skip_serializing_if = "Option::is_none")]
    spec: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    verdicts: Option<Verdicts>,
    /// What the link carried (`--uart`, `--can`).
    #[serde(skip_serializing_if = "Option::is_none")]
    link: Option<crate::cli_link::LinkSummary>,
    /// Capture-to-sent latency and drops of the threaded pipeline.
    latency: Latency,
    /// With `--spec`: the whole weld's verdict, worst finding and stretches.
    #[serde(skip_serializing_if = "Option::is_none")]
    weld: Option<WeldVerdict>,
}

/// The core weld sensor's memory per stage, bytes: one arena. Lock-on's windows
/// (`lock_on_windows` of `lock_on_window` each) and the band's stages (row store, waiting rows,
/// band matcher, samples) share one region, `shared`; the section's points reuse the samples'
/// memory.
#[derive(Serialize)]
struct SensorMemory {
    rectifier: usize,
    folded_table: usize,
    band_matcher: usize,
    lock_on_window: usize,
    lock_on_windows: usize,
    row_store: usize,
    waiting_rows: usize,
    samples_then_points: usize,
    tracking: usize,
    survey_matcher: usize,
    survey_samples: usize,
    survey: usize,
    band_columns: usize,
    shared: usize,
    section_bins: usize,
    matcher_row: usize,
    section_points: usize,
    total: usize,
}

impl SensorMemory {
    fn of(m: &weldstereo_core::sensor::Memory, columns: usize) -> Self {
        Self {
            rectifier: m.rectifier,
            folded_table: m.folded_table,
            band_matcher: m.matcher,
            lock_on_window: m.lock_on,
            lock_on_windows: m.parallel_locks(),
            row_store: m.store,
            waiting_rows: m.waiting,
            samples_then_points: m.samples,
            tracking: m.band(),
            survey_matcher: m.survey_matcher,
            survey_samples: m.survey_samples,
            survey: m.survey(),
            band_columns: columns,
            shared: m.shared(),
            section_bins: m.bins,
            matcher_row: m.out_row,
            section_points: m.samples / std::mem::size_of::<SectionPoint>(),
            total: m.total(),
        }
    }
}

#[derive(Serialize)]
struct Verdicts {
    pass: usize,
    fail: usize,
    unmeasured: usize,
}

fn create(path: &Path) -> Result<std::io::BufWriter<std::fs::File>, Error> {
    let f = std::fs::File::create(path)
        .map_err(|e| Error::file(path, format!("cannot create: {e}")))?;
    Ok(std::io::BufWriter::new(f))
}

fn put(w: &mut impl std::io::Write, path: &Path, text: &str) -> Result<(), Error> {
    w.write_all(text.as_bytes())
        .and_then(|_| w.flush())
        .map_err(|e| Error::file(path, format!("cannot write: {e}")))
}

/// Disparity per mm of height below which `run` warns that the rig cannot resolve the
/// measures' tolerances, px.
const MIN_PX_PER_MM: f64 = 1.0;
/// The band matcher's disparity noise on a flat plate (README), px.
const MATCHER_NOISE_PX: f64 = 0.15;

/// Frames each queue between the threads holds: two frames of slack on a live source.
const QUEUE_FRAMES: usize = 2;

/// A source frame: both views, its capture time (µs), and the mock's truth.
type RawFrame = (Grey, Grey, Option<u64>, Option<truth::Truth>);

/// A frame from the acquisition thread.
struct Acquired {
    f: usize,
    frame: Result<RawFrame, Error>,
    /// When it was captured (delivered by the source).
    at: Instant,
}

/// A frame from the processing thread.
struct Processed {
    f: usize,
    result: FrameResult,
    /// The sensor's message.
    wire: Profile,
    judged: Option<Judgement>,
    /// Position along the weld, mm.
    at_mm: Option<f64>,
    /// The joint, once the sensor knows it: a lap fillet.
    fillet: Option<bool>,
    us: Option<u64>,
    truth: Option<truth::Truth>,
    /// When the frame was captured.
    at: Instant,
    /// When the last frame its median takes (the frame `latency_frames` later, or the last
    /// one at the end) was captured.
    done: Instant,
    /// Host pipeline time, ms (none for an unreadable frame).
    ms: Option<f64>,
    /// The first band frame's views and disparities, for the report.
    last: Option<Box<LastFrame>>,
}

/// Set once Ctrl-C is pressed: the source stops, the other stages drain, outputs are flushed.
fn stop_on_ctrl_c() -> &'static AtomicBool {
    static STOP: AtomicBool = AtomicBool::new(false);
    static HANDLER: std::sync::Once = std::sync::Once::new();
    HANDLER.call_once(|| {
        if let Err(e) = ctrlc::set_handler(|| STOP.store(true, Ordering::Relaxed)) {
            eprintln!("weldstereo: warning: Ctrl-C will not stop the run cleanly: {e}");
        }
    });
    &STOP
}

/// The acquisition stage: every frame of the source, paced at its capture times with `--pace`.
fn acquire(
    a: &RunArgs,
    source: &Source,
    mut first: Option<RawFrame>,
    out: &Queue<Acquired>,
    stop: &AtomicBool,
) {
    let start = Instant::now();
    let period_us = 1e6 / source.fps().unwrap_or(30.0);
    let mut t0 = None;
    for f in 0..source.len() {
        if stop.load(Ordering::Relaxed) {
            break;
        }
        let frame = match first.take() {
            Some(cached) => Ok(cached),
            None => source.frame(f, a.weld.behind),
        };
        if frame.is_err() && stop.load(Ordering::Relaxed) {
            break;
        }
        if a.pace {
            let us = frame.as_ref().ok().and_then(|x| x.2).map(|us| {
                let t0 = *t0.get_or_insert(us);
                us.saturating_sub(t0)
            });
            let due = start + Duration::from_micros(us.unwrap_or((f as f64 * period_us) as u64));
            std::thread::sleep(due.saturating_duration_since(Instant::now()));
        }
        let at = Instant::now();
        if !out.push(Acquired { f, frame, at }) {
            break;
        }
    }
}

/// What a frame leaves with the host while the sensor holds its report back for the median.
struct Waiting {
    f: usize,
    /// The frame's section points (the sensor keeps only the last frame's).
    points: Vec<(f32, f32)>,
    fillet: Option<bool>,
    us: Option<u64>,
    truth: Option<truth::Truth>,
    at: Instant,
    ms: Option<f64>,
    last: Option<Box<LastFrame>>,
}

impl Waiting {
    /// The frame with its report, given out once the frame captured at `done` was in.
    fn with(self, report: &Report, done: Instant) -> Processed {
        Processed {
            f: self.f,
            result: weld::frame_result(report, self.points),
            wire: report.profile.clone(),
            judged: report.judged.clone(),
            at_mm: report.position_mm,
            fillet: self.fillet,
            us: self.us,
            truth: self.truth,
            at: self.at,
            done,
            ms: self.ms,
            last: self.last,
        }
    }
}

/// The processing stage: the core weld sensor on each frame. The sensor gives each frame's
/// report [`WeldSensor::latency_frames`] frames later (its median is centred on the frame);
/// at the end the reports still held are flushed, so every frame leaves once, in order.
fn process_frames(
    a: &RunArgs,
    sensor: &mut WeldSensor<'_>,
    source: &Source,
    (input, out): (&Queue<Acquired>, &Queue<Processed>),
    rows: &mut Rows,
    bar: &indicatif::ProgressBar,
) {
    let warn = |f: usize, e: &Error| bar.suspend(|| eprintln!("weldstereo: frame {f}: {e}"));
    let size = sensor.config().raw_size;
    let mut snapshot_taken = false;
    let mut waiting = std::collections::VecDeque::new();
    let give =
        |waiting: &mut std::collections::VecDeque<Waiting>, report: &Report, done| match waiting
            .pop_front()
        {
            Some(w) => out.push(w.with(report, done)),
            None => true,
        };
    let mut latest = None;
    while let Some(Acquired { f, frame, at }) = input.pop() {
        latest = Some(at);
        let stamp = weldstereo_core::sensor::Stamp {
            timestamp_us: frame.as_ref().ok().and_then(|x| x.2),
            position_mm: source.position_mm(f),
        };
        let started = sensor.frames();
        let (mut us, mut truth, mut ms, mut last) = (None, None, None, None);
        match frame {
            Ok((l, r, t_us, t)) => {
                (us, truth) = (t_us, t);
                let start = Instant::now();
                let fed = given_disparity(a, f, &size).and_then(|given| match given {
                    Some(d) => weld::feed_matched(sensor, &l, &r, &d, stamp).map(|_| ()),
                    None => weld::feed(sensor, &l, &r, stamp).map(|_| ()),
                });
                ms = Some(start.elapsed().as_secs_f64() * 1e3);
                if let Err(e) = fed {
                    warn(f, &e);
                    if sensor.frames() == started {
                        sensor.skip_frame(stamp, Status::BAD_FRAME);
                    }
                }
                rows.frame(stamp, Fed::Rows(&l, &r));
                // The report's snapshot: the first frame measured from (not acquisition's).
                let band = matches!(sensor.last_kind(), FrameKind::Whole | FrameKind::Window);
                let snapshot = band && !snapshot_taken;
                if snapshot || !a.save.is_empty() {
                    match weld::inspect(sensor, &l, &r) {
                        Ok(frame) => {
                            if let Err(e) = save_frame(a, f, sensor, &frame, size.0) {
                                warn(f, &e);
                            }
                            if snapshot {
                                snapshot_taken = true;
                                last = Some(Box::new(frame));
                            }
                        }
                        Err(e) => warn(f, &e),
                    }
                }
            }
            Err(e) => {
                warn(f, &e);
                sensor.skip_frame(stamp, Status::UNREADABLE);
                rows.frame(stamp, Fed::Skipped(Status::UNREADABLE));
            }
        }
        let kind = sensor.last_kind();
        if std::env::var_os("WELDSTEREO_DEBUG").is_some() {
            eprintln!(
                "frame {f}: {ms:?} ms {kind:?} counts {:?} track {:?}",
                sensor.counts(),
                sensor.track().map(|t| (t.setup, t.joint, t.surveying))
            );
        }
        waiting.push_back(Waiting {
            f,
            points: sensor.points().collect(),
            fillet: sensor
                .track()
                .filter(|t| !t.surveying || kind == FrameKind::Survey)
                .map(|t| matches!(t.joint, weld::Joint::Lap { .. })),
            us,
            truth,
            at,
            ms,
            last,
        });
        if let Some(report) = sensor.report() {
            if !give(&mut waiting, report, at) {
                return;
            }
        }
    }
    let Some(done) = latest else {
        return;
    };
    while let Some(report) = sensor.flush() {
        if !give(&mut waiting, report, done) {
            return;
        }
    }
}

/// `--rows-out`: the rows file, if asked for; a write error stops it and is reported when the
/// run ends (the profiles go on being written).
struct Rows {
    file: Option<RowsWriter>,
    failed: Option<Error>,
}

impl Rows {
    fn open(path: Option<&Path>, size: (usize, usize)) -> Result<Self, Error> {
        Ok(Self {
            file: path.map(|p| RowsWriter::create(p, size)).transpose()?,
            failed: None,
        })
    }

    fn frame(&mut self, stamp: weldstereo_core::sensor::Stamp, fed: Fed<'_>) {
        if let Some(Err(e)) = self.file.as_mut().map(|w| w.frame(stamp, fed)) {
            self.file = None;
            self.failed = Some(e);
        }
    }

    fn finish(self) -> Result<(), Error> {
        match (self.failed, self.file) {
            (Some(e), _) => Err(Error(format!("--rows-out: {e}"))),
            (None, Some(w)) => w.finish(),
            (None, None) => Ok(()),
        }
    }
}

/// Capture-to-sent latency of every frame, and the throughput.
#[derive(Default)]
struct LatencyClock {
    ms: Vec<f64>,
    /// From the capture of the last frame each one's median takes.
    after_window_ms: Vec<f64>,
    start: Option<Instant>,
    /// Frames each report waits for, for the median.
    wait_frames: usize,
}

/// Latency percentiles and throughput, for `summary.json`.
#[derive(Serialize)]
struct Latency {
    /// Frames through every stage.
    frames: usize,
    /// Frames dropped by a stage that fell behind (`--pace`).
    dropped: usize,
    /// Capture to profile written and sent, ms: with the wait for the `median_wait_frames`
    /// frames after it that the frame's median takes.
    p50_ms: f64,
    p99_ms: f64,
    max_ms: f64,
    /// Frames a frame's profile waits for (its median is centred on it): `--smooth` / 2.
    median_wait_frames: usize,
    /// From the capture of the last frame a profile's median takes to the profile sent, ms:
    /// the latency without that wait.
    after_window_p50_ms: f64,
    after_window_p99_ms: f64,
    /// Frames out per second of wall time.
    throughput_fps: f64,
    /// The run was stopped by Ctrl-C.
    interrupted: bool,
}

impl LatencyClock {
    fn add(&mut self, d: Duration, after_window: Duration) {
        self.start.get_or_insert_with(Instant::now);
        self.ms.push(d.as_secs_f64() * 1e3);
        self.after_window_ms.push(after_window.as_secs_f64() * 1e3);
    }

    fn fps(&self) -> f64 {
        let secs = self.start.map_or(0.0, |s| s.elapsed().as_secs_f64());
        if secs > 0.0 {
            (self.ms.len().saturating_sub(1)) as f64 / secs
        } else {
            0.0
        }
    }

    fn percentile(&self, q: f64) -> f64 {
        percentile(&self.ms, q)
    }
    /// The live status line.
    fn status(&self, dropped: usize) -> String {
        let recent = LatencyClock {
            ms: self.ms.iter().rev().take(100).copied().collect(),
            ..LatencyClock::default()
        };
        format!(
            "{:.1} fps, latency p50 {:.0} ms, {dropped} dropped",
            self.fps(),
            recent.percentile(0.5)
        )
    }

    fn summary(&self, dropped: usize, interrupted: bool) -> Latency {
        Latency {
            frames: self.ms.len(),
            dropped,
            p50_ms: self.percentile(0.5),
            p99_ms: self.percentile(0.99),
            max_ms: self.percentile(1.0),
            median_wait_frames: self.wait_frames,
            after_window_p50_ms: percentile(&self.after_window_ms, 0.5),
            after_window_p99_ms: percentile(&self.after_window_ms, 0.99),
            throughput_fps: self.fps(),
            interrupted,
        }
    }
}

/// The `q` quantile of `v` (0 when empty).
fn percentile(v: &[f64], q: f64) -> f64 {
    let mut v = v.to_vec();
    v.sort_by(f64::total_cmp);
    v.get(((v.len() as f64 - 1.0) * q).round() as usize)
        .copied()
        .unwrap_or(0.0)
}

/// `a` with the `--config` file's values where the command line gave none (`m`: its matches),
/// and the file.
fn with_config(
    a: &RunArgs,
    m: Option<&clap::ArgMatches>,
) -> Result<(RunArgs, Option<Config>), Error> {
    let (Some(path), Some(m)) = (&a.config, m) else {
        return Ok((a.clone(), None));
    };
    let c = Config::load(path)?;
    let mut a = a.clone();
    let (cam, weld, link) = (&c.camera, &c.weld, &c.link);
    let some = |v: Option<&String>| v.map(|v| Some(v.clone()));
    merge(m, "source", &mut a.source, cam.source.as_ref());
    merge(
        m,
        "calib",
        &mut a.calib,
        cam.calib.clone().map(Some).as_ref(),
    );
    merge(
        m,
        "format",
        &mut a.format,
        some(cam.format.as_ref()).as_ref(),
    );
    merge(m, "fps", &mut a.fps, c.whole_fps(path)?.map(Some).as_ref());
    merge(
        m,
        "exposure_us",
        &mut a.exposure_us,
        cam.exposure_us.map(Some).as_ref(),
    );
    merge(m, "gain", &mut a.gain, cam.gain.map(Some).as_ref());
    merge(m, "controls", &mut a.controls, cam.controls.as_ref());
    merge(m, "depth", &mut a.depth, cam.depth.as_ref());
    merge(
        m,
        "max_skew_us",
        &mut a.max_skew_us,
        cam.max_skew_us.as_ref(),
    );
    a.weld.merge(m, weld);
    a.link.merge(m, link);
    Ok((a, Some(c)))
}

pub fn run(a: &RunArgs, m: Option<&clap::ArgMatches>) -> Result<(), Error> {
    let (a, config) = with_config(a, m)?;
    if let (Some(path), Some(c), Some(_)) = (&a.config, &config, &a.sensor) {
        if c.weld != weldstereo_host::config::Weld::default() {
            return Err(Error::file(
                path,
                "[weld] cannot be given with --sensor: the weld settings are the sensor image's",
            ));
        }
    }
    let (a, image) = with_sensor_image(a)?;
    let a = &a;
    std::fs::create_dir_all(&a.out)
        .map_err(|e| Error::file(&a.out, format!("cannot create folder: {e}")))?;
    let (source, cal) = Source::open(a)?;
    if let (Some(path), Some(c)) = (&a.config, &config) {
        if let Some((w, h)) = c.size().filter(|s| *s != (cal.width, cal.height)) {
            return Err(Error::file(
                path,
                format!(
                    "camera.width x height {w}x{h}: the source's frames are {}x{}",
                    cal.width, cal.height
                ),
            ));
        }
    }
    let n = source.len();
    let settings = a.weld.settings()?;
    let travel_given = a.weld.travel_mm_s()?;
    let spec_arg = match &image {
        Some(img) => img.cfg.spec.map(|source| SpecArg { source, file: None }),
        None => a.weld.spec()?,
    };
    if let Some(dir) = a.disparity.as_ref().filter(|d| !d.is_dir()) {
        return Err(Error(format!(
            "--disparity: {} is not a folder",
            dir.display()
        )));
    }
    let period_s = 1.0 / source.fps().unwrap_or(30.0);
    let mut link_out = crate::cli_link::LinkOut::open(&a.link, period_s)?;
    let cal_size = (cal.width, cal.height);
    // From an image, the image's travel speed and positions, as the sensor has them.
    let (travel, positions) = match &image {
        Some(img) => (img.cfg.travel_mm_s, img.cfg.positions),
        None => (
            travel_given.or(source.travel_mm_s()),
            source.has_positions(),
        ),
    };
    // The rules over the length (AWS D1.1's accumulated undercut, ISO 5817's short
    // imperfections) need each profile's place: a travel speed or positions.
    let placed = travel.is_some() || positions;
    let settings = sensor_settings(settings, spec_arg.as_ref(), travel, a.whole, positions);
    // The joint is the sensor's to find: the rules of both, for the report and the weld's
    // verdict.
    let rules_for = |joint| {
        spec_arg
            .as_ref()
            .map(|s| s.rules(joint, placed))
            .transpose()
    };
    let (rules_butt, rules_fillet) = (
        rules_for(Joint::Butt)?,
        rules_for(Joint::Fillet).ok().flatten(),
    );
    let mut parts = match &image {
        Some(img) => {
            if img.cfg.raw_size != cal_size {
                let (w, h) = img.cfg.raw_size;
                return Err(Error::file(
                    &img.path,
                    format!(
                        "raw size {w}x{h}: the source's frames are {}x{}",
                        cal.width, cal.height
                    ),
                ));
            }
            img.parts()?
        }
        None => SensorParts::new(&cal, &settings)?,
    };
    let memory = parts.memory();
    let band_columns = parts.config().tracking_columns();
    let mut sensor = parts.sensor()?;
    let csv_path = a.out.join("profiles.csv");
    let jsonl_path = a.out.join("profiles.jsonl");
    let (mut csv, mut jsonl) = (create(&csv_path)?, create(&jsonl_path)?);
    put(&mut csv, &csv_path, &format!("{}\n", truth::HEADER))?;
    let mut truth_text = format!("{}\n", truth::HEADER);
    let mut truth_more = format!("{}\n", truth::MEASURES_HEADER);
    let more_path = a.out.join("measures.csv");
    let mut more = create(&more_path)?;
    put(
        &mut more,
        &more_path,
        &format!("{}\n", truth::MEASURES_HEADER),
    )?;
    let mut fillet_joint: Option<bool> = None;
    let mut first_us: Option<u64> = None;
    let mut verdicts = [0usize; 3];
    let mut weld: Option<WeldJudge<STRETCHES>> = None;
    let spec_of = |fillet: bool| {
        let r = if fillet { &rules_fillet } else { &rules_butt };
        r.as_ref().map(|r| *r.spec())
    };
    let mut pages = ReportPages::new(n, spec_of(false).as_ref());
    let bar = if source.is_live() && a.frames.is_none() {
        indicatif::ProgressBar::new_spinner()
    } else {
        indicatif::ProgressBar::new(n as u64)
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:30} {pos}/{len} {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let (mut measured, mut flagged, mut widths, mut heights) = (0, 0, Vec::new(), Vec::new());
    let mut times = Vec::new();
    let when_full = if a.pace || source.is_live() {
        WhenFull::DropOldest
    } else {
        WhenFull::Wait
    };
    let acquired = Queue::new(QUEUE_FRAMES, when_full);
    let processed = Queue::new(QUEUE_FRAMES, when_full);
    let mut clock = LatencyClock {
        wait_frames: sensor.latency_frames(),
        ..LatencyClock::default()
    };
    let stop = stop_on_ctrl_c();
    let sensor_ref = &mut sensor;
    let mut rows = Rows::open(a.rows_out.as_deref(), cal_size)?;
    let rows_ref = &mut rows;
    let outcome = std::thread::scope(|sc| {
        sc.spawn(|| {
            acquire(a, &source, None, &acquired, stop);
            acquired.close();
        });
        sc.spawn(|| {
            process_frames(
                a,
                sensor_ref,
                &source,
                (&acquired, &processed),
                rows_ref,
                &bar,
            );
            processed.close();
        });
        let result = (|| -> Result<(), Error> {
            while let Some(Processed {
                f,
                result,
                wire,
                judged,
                at_mm,
                fillet,
                us,
                truth,
                at,
                done,
                ms,
                last,
            }) = processed.pop()
            {
                times.extend(ms);
                if let Some(t) = truth {
                    let _ = writeln!(truth_text, "{}", t.csv());
                    let _ = writeln!(truth_more, "{}", t.measures_csv());
                }
                if fillet.is_some() {
                    fillet_joint = fillet;
                }
                if let (None, Some(t)) = (first_us, us) {
                    first_us = Some(t);
                }
                let is_fillet = fillet_joint.unwrap_or(false);
                let spec = spec_of(is_fillet);
                let placed_mm = at_mm.map(|v| v as f32);
                if let Some(j) = &judged {
                    let k = match j.verdict {
                        Verdict::Pass => 0,
                        Verdict::Fail => 1,
                        Verdict::Unmeasured => 2,
                    };
                    verdicts[k] += 1;
                    let rules = if is_fillet {
                        &rules_fillet
                    } else {
                        &rules_butt
                    };
                    if weld.is_none() {
                        weld = rules.as_ref().map(|r| r.weld());
                    }
                    if let Some(w) = weld.as_mut() {
                        w.push(f as u32, placed_mm, j);
                    }
                }
                pages.add(f, at_mm, &result, judged.as_ref(), spec.as_ref());
                if let Some(last) = &last {
                    pages.snapshot(f, &result, last, cal_size);
                }
                if let Some(m) = columns(&result) {
                    measured += 1;
                    widths.push(f64::from(m[0]));
                    heights.push(f64::from(m[1]));
                }
                if !result.flags.is_empty() {
                    flagged += 1;
                }
                put(&mut csv, &csv_path, &format!("{}\n", link::csv_row(&wire)))?;
                if let Some(l) = &mut link_out {
                    let t = us.zip(first_us).map_or(f as f64 * period_s, |(t, t0)| {
                        t.saturating_sub(t0) as f64 * 1e-6
                    });
                    l.send(&wire, t);
                }
                let joint = match fillet_joint {
                    Some(true) => "lap-fillet",
                    Some(false) => "bead-on-plate",
                    None => "unknown",
                };
                put(
                    &mut more,
                    &more_path,
                    &format!("{}\n", measures_row(f, joint, &result)),
                )?;
                let mut line = format!(
                    "{{\"frame\":{f},\"profile_row\":{},\"points\":[",
                    result.profile_row.map_or("null".into(), |r| r.to_string())
                );
                for (i, (s, h)) in result.points.iter().enumerate() {
                    let _ = write!(line, "{}[{s:.3},{h:.4}]", if i > 0 { "," } else { "" });
                }
                line.push(']');
                if let Some(raw) = result.raw {
                    line.push_str(",\"raw\":[");
                    for (i, v) in raw.iter().enumerate() {
                        let sep = if i > 0 { "," } else { "" };
                        let _ = if v.is_finite() {
                            write!(line, "{sep}{v:.4}")
                        } else {
                            write!(line, "{sep}null")
                        };
                    }
                    line.push(']');
                }
                line.push_str("}\n");
                put(&mut jsonl, &jsonl_path, &line)?;
                clock.add(at.elapsed(), done.elapsed());
                bar.set_message(clock.status(acquired.dropped() + processed.dropped()));
                bar.inc(1);
            }
            Ok(())
        })();
        // On an error here, stop the other stages too.
        acquired.close();
        processed.close();
        result
    });
    bar.finish_and_clear();
    outcome?;
    rows.finish()?;
    let interrupted = stop.load(std::sync::atomic::Ordering::Relaxed);
    let dropped = acquired.dropped() + processed.dropped() + source.unmatched();
    if matches!(source, Source::Mock { .. }) {
        for (name, text) in [
            ("truth.csv", &truth_text),
            ("truth_measures.csv", &truth_more),
        ] {
            std::fs::write(a.out.join(name), text)
                .map_err(|e| Error::file(&a.out.join(name), e))?;
        }
    }
    let mean = |v: &[f64]| (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64);
    times.sort_by(f64::total_cmp);
    let counts = sensor.counts();
    let track = sensor.track().copied();
    let resolution = sensor.px_per_mm_height().map(f64::from);
    if let Some(r) = resolution.filter(|r| *r < MIN_PX_PER_MM) {
        eprintln!(
            "weldstereo: warning: the rig resolves {r:.2} px of disparity per mm of height at the \
             plate (about {MIN_PX_PER_MM} needed): heights and undercuts finer than {:.2} mm are \
             lost in the matcher's noise",
            MATCHER_NOISE_PX / r
        );
    }
    let p = track.map_or(Default::default(), |t| t.plate_disparity);
    if counts.points_dropped > 0 {
        eprintln!(
            "weldstereo: warning: {} section points did not fit the section buffer and were not \
             measured (summary.json: section_points_dropped)",
            counts.points_dropped
        );
    }
    if counts.rows_unkept > 0 {
        eprintln!(
            "weldstereo: warning: {} rows of whole frames' sections were not kept and read as \
             unmatched (summary.json: section_rows_unkept)",
            counts.rows_unkept
        );
    }
    let joint = match track.map(|t| t.joint) {
        Some(weld::Joint::Lap { .. }) => "lap-fillet",
        Some(weld::Joint::Bead) => "bead-on-plate",
        None => "unknown",
    };
    let spec = spec_of(fillet_joint.unwrap_or(false));
    let windows = counts.windows;
    let summary = Summary {
        joint,
        frames: n,
        measured,
        flagged,
        width_mm_mean: mean(&widths),
        height_mm_mean: mean(&heights),
        smooth_frames: a.weld.smooth,
        band_disparities: track.map_or(0, |t| t.setup.num),
        px_per_mm_height: resolution,
        plate_disparity_plane: [p.a, p.b, p.c],
        working_memory_bytes: memory.total(),
        section_memory_bytes: memory.store + memory.samples + memory.bins + memory.waiting,
        sensor_memory: SensorMemory::of(&memory, band_columns),
        section_points_dropped: counts.points_dropped,
        section_rows_unkept: counts.rows_unkept,
        process_ms_median: times.get(times.len() / 2).copied().unwrap_or(0.0),
        frames_locking: counts.locking,
        frames_matched_whole: counts.whole,
        frames_matched_in_window: windows,
        window_rows_mean: (windows > 0).then(|| counts.window_rows as f64 / windows as f64),
        window_columns_mean: (windows > 0).then(|| counts.window_columns as f64 / windows as f64),
        window_misses: counts.window_misses,
        relocks: counts.relocks,
        latency: clock.summary(dropped, interrupted),
        spec: a.weld.spec.clone(),
        config: a.config.clone(),
        weld: spec
            .as_ref()
            .map(|_| weld_verdict(&weld.unwrap_or_else(|| WeldJudge::new(None)))),
        link: link_out.map(|l| l.finish()),
        verdicts: spec.map(|_| Verdicts {
            pass: verdicts[0],
            fail: verdicts[1],
            unmeasured: verdicts[2],
        }),
    };
    let report = pages.finish(a, joint, &summary);
    let rp = a.out.join("report.html");
    std::fs::write(&rp, report.html())
        .map_err(|e| Error::file(&rp, format!("cannot write: {e}")))?;
    let text = serde_json::to_string_pretty(&summary).map_err(|e| Error(e.to_string()))?;
    let sp = a.out.join("summary.json");
    std::fs::write(&sp, text + "\n").map_err(|e| Error::file(&sp, format!("cannot write: {e}")))?;
    if track.is_none() {
        return Err(Error(format!(
            "lock-on: no plate found between {:.0} and {:.0} mm in any of the {} frames (outputs written to {})",
            WORKING_RANGE_MM.0,
            WORKING_RANGE_MM.1,
            summary.latency.frames,
            a.out.display()
        )));
    }
    let l = &summary.latency;
    println!(
        "{} frames, {measured} measured, {flagged} flagged{}; mean width {} mm, height {} mm; {:.1} ms per frame (host pipeline, median); latency p50 {:.0} ms, p99 {:.0} ms (with the median's wait for {} frames; p50 {:.0} ms from the last), {} dropped; outputs in {}",
        l.frames,
        if interrupted { " (stopped by Ctrl-C)" } else { "" },
        summary.width_mm_mean.map_or("-".into(), |v| format!("{v:.2}")),
        summary.height_mm_mean.map_or("-".into(), |v| format!("{v:.2}")),
        summary.process_ms_median,
        l.p50_ms,
        l.p99_ms,
        l.median_wait_frames,
        l.after_window_p50_ms,
        l.dropped,
        a.out.display()
    );
    Ok(())
}

#[derive(Args)]
pub struct EvalProfilesArgs {
    /// Truth (truth.csv of a synthetic session).
    #[arg(long)]
    truth: PathBuf,
    /// Measures (profiles.csv of a run).
    #[arg(long)]
    profiles: PathBuf,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

type Table = Vec<std::collections::HashMap<String, String>>;

fn read_table(path: &Path) -> Result<Table, Error> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::file(path, e))?;
    let mut lines = text.lines();
    let header: Vec<String> = lines
        .next()
        .ok_or_else(|| Error::file(path, "empty file"))?
        .split(',')
        .map(str::to_string)
        .collect();
    if !header.iter().any(|h| h == "frame") {
        return Err(Error::file(path, "no `frame` column"));
    }
    Ok(lines
        .map(|l| {
            header
                .iter()
                .cloned()
                .zip(l.split(',').map(str::to_string))
                .collect()
        })
        .collect())
}

#[derive(Serialize)]
struct MetricReport {
    metric: &'static str,
    tolerance: f64,
    frames: usize,
    measured: usize,
    within: f64,
    /// Mean signed error (measured - truth).
    bias: Option<f64>,
    /// Standard deviation of the signed error.
    sd: Option<f64>,
    median_abs_error: Option<f64>,
    p95_abs_error: Option<f64>,
    max_abs_error: Option<f64>,
}

type Row = std::collections::HashMap<String, String>;

/// The errors of column `col` of `got` against `truth`, matched by frame.
fn metric(truth: &Table, got: &Table, metric: &'static str, tol: f64) -> MetricReport {
    let by_frame: std::collections::HashMap<&str, &Row> = got
        .iter()
        .filter_map(|r| r.get("frame").map(|f| (f.as_str(), r)))
        .collect();
    let num = |r: &Row, k: &str| r.get(k).and_then(|v| v.parse::<f64>().ok());
    let mut errs = Vec::new();
    let mut frames = 0;
    for t in truth {
        let Some(tv) = num(t, metric) else { continue };
        frames += 1;
        let Some(frame) = t.get("frame") else {
            continue;
        };
        if let Some(v) = by_frame.get(frame.as_str()).and_then(|r| num(r, metric)) {
            errs.push(v - tv);
        }
    }
    let n = errs.len() as f64;
    let bias = (n > 0.0).then(|| errs.iter().sum::<f64>() / n);
    let sd = bias.map(|b| (errs.iter().map(|e| (e - b).powi(2)).sum::<f64>() / n).sqrt());
    let mut errs: Vec<f64> = errs.iter().map(|e| e.abs()).collect();
    errs.sort_by(f64::total_cmp);
    let pick =
        |q: f64| (!errs.is_empty()).then(|| errs[((errs.len() - 1) as f64 * q).round() as usize]);
    let within = errs.iter().filter(|e| **e <= tol).count() as f64 / frames.max(1) as f64;
    MetricReport {
        metric,
        tolerance: tol,
        frames,
        measured: errs.len(),
        within,
        bias,
        sd,
        median_abs_error: pick(0.5),
        p95_abs_error: pick(0.95),
        max_abs_error: pick(1.0),
    }
}

/// Tolerances of the measures, from the accuracy targets (throat and convexity as the
/// height's).
const METRICS: [(&str, f64); 7] = [
    ("width_mm", 0.3),
    ("height_mm", 0.15),
    ("toe_left_deg", 5.0),
    ("toe_right_deg", 5.0),
    ("undercut_left_mm", 0.15),
    ("undercut_right_mm", 0.15),
    ("area_mm2", f64::INFINITY),
];
const MORE_METRICS: [(&str, f64); 2] = [("throat_mm", 0.15), ("convexity_mm", 0.15)];

pub fn eval_profiles(a: &EvalProfilesArgs) -> Result<(), Error> {
    let got = read_table(&a.profiles)?;
    // Frames the sensor spent locking on to the plate carry no measurement by design (the
    // message says so): they are not scored. A frame that fails after the lock still counts.
    let locking: std::collections::HashSet<String> = got
        .iter()
        .filter(|r| {
            r.get("flags")
                .is_some_and(|f| f.split('|').any(|x| x == "locking"))
        })
        .filter_map(|r| r.get("frame").cloned())
        .collect();
    let scored = |t: Table| -> Table {
        t.into_iter()
            .filter(|r| r.get("frame").is_none_or(|f| !locking.contains(f)))
            .collect()
    };
    let truth = scored(read_table(&a.truth)?);
    let mut reports: Vec<MetricReport> = METRICS
        .iter()
        .map(|(m, tol)| metric(&truth, &got, m, *tol))
        .collect();
    // The extra measures, when both runs wrote them beside the tables.
    let beside = |p: &Path, name: &str| p.parent().map(|d| d.join(name)).filter(|p| p.exists());
    if let (Some(t), Some(g)) = (
        beside(&a.truth, "truth_measures.csv"),
        beside(&a.profiles, "measures.csv"),
    ) {
        let (truth, got) = (scored(read_table(&t)?), read_table(&g)?);
        for (m, tol) in MORE_METRICS {
            let r = metric(&truth, &got, m, tol);
            if r.frames > 0 {
                reports.push(r);
            }
        }
    }
    if a.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&reports).map_err(|e| Error(e.to_string()))?
        );
        return Ok(());
    }
    let f = |v: Option<f64>| v.map_or("-".into(), |v| format!("{v:.3}"));
    let mut out = std::io::stdout().lock();
    if !locking.is_empty() {
        let _ = writeln!(
            out,
            "{} frame(s) spent locking on to the plate, not scored",
            locking.len()
        );
    }
    let _ = writeln!(
        out,
        "{:<18} {:>6} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8}",
        "metric", "frames", "measured", "bias", "sd", "median", "p95", "max", "within"
    );
    for r in &reports {
        let tol = if r.tolerance.is_finite() {
            format!("{:.0}%", r.within * 100.0)
        } else {
            "-".into()
        };
        let _ = writeln!(
            out,
            "{:<18} {:>6} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8}",
            r.metric,
            r.frames,
            r.measured,
            r.bias.map_or("-".into(), |v| format!("{v:+.3}")),
            f(r.sd),
            f(r.median_abs_error),
            f(r.p95_abs_error),
            f(r.max_abs_error),
            tol
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn metric_reports_signed_bias_and_spread() {
        let table = |vals: &[f64]| -> Table {
            vals.iter()
                .enumerate()
                .map(|(i, v)| {
                    Row::from([
                        ("frame".to_string(), i.to_string()),
                        ("width_mm".to_string(), v.to_string()),
                    ])
                })
                .collect()
        };
        let truth = table(&[8.0, 8.0, 8.0, 8.0]);
        let got = table(&[8.1, 7.9, 8.3, 8.1]);
        let m = metric(&truth, &got, "width_mm", 0.15);
        // Errors +0.1, -0.1, +0.3, +0.1: mean +0.1, sd sqrt(0.02) = 0.141.
        assert!((m.bias.unwrap() - 0.1).abs() < 1e-9, "{:?}", m.bias);
        assert!((m.sd.unwrap() - 0.02f64.sqrt()).abs() < 1e-9, "{:?}", m.sd);
        assert_eq!((m.measured, m.within), (4, 0.75));
        assert!((m.max_abs_error.unwrap() - 0.3).abs() < 1e-9);
    }
}
