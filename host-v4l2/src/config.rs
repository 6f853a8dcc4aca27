//! The sensor's configuration file: one TOML file that describes a sensor (its cameras, the
//! weld and its spec, the output link) for both `weldstereo run --config FILE` and
//! `weldstereo-sim --config FILE`, so the board a configuration is simulated on is the one the
//! host runs; `weldstereo calib export --config FILE` puts its camera's calibration and its
//! `[weld]` keys in a sensor image.
//!
//! Every key is optional and stands for the command-line option of the same meaning; an option
//! given on the command line wins over the file. Unknown keys are refused, with the file and
//! line. Relative paths (`camera.calib`, a `weld.spec` file) are taken from the file's folder.
//!
//! ```
//! use weldstereo_host::config::Config;
//! let c = Config::parse(
//!     "[camera]\nwidth = 640\nheight = 480\nfps = 60\n[link]\nbaud = 921600\n",
//!     std::path::Path::new("sensor.toml"),
//! )
//! .unwrap();
//! assert_eq!((c.camera.width, c.camera.fps, c.link.baud), (Some(640), Some(60.0), Some(921600)));
//! let e = Config::parse("[camera]\nwidht = 640\n", "sensor.toml".as_ref()).unwrap_err();
//! assert!(e.to_string().starts_with("sensor.toml: line 2: unknown field `widht`"), "{e}");
//! ```

use crate::Error;
use std::path::{Path, PathBuf};
use weldstereo_core::profile::levels::Level;

/// UART baud rate when neither the command line nor the file gives one.
pub const DEFAULT_BAUD: u32 = 115_200;
/// Classic CAN bit rate when neither gives one.
pub const DEFAULT_CAN_BITRATE: u32 = 500_000;

/// A sensor configuration file.
#[derive(Clone, Debug, Default, PartialEq, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    /// The cameras.
    pub camera: Camera,
    /// The matcher, as the simulator models it (`run` finds its band at lock-on).
    pub matcher: Matcher,
    /// The weld and its spec.
    pub weld: Weld,
    /// The output link.
    pub link: Link,
}

/// `[camera]`.
#[derive(Clone, Debug, Default, PartialEq, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Camera {
    /// `run --source` (`v4l2:A,B`, `v4l2-sbs:A`, `frames:DIR`, `mock[:PRESET]`).
    pub source: Option<String>,
    /// `run --calib`.
    pub calib: Option<PathBuf>,
    /// Image width, px: the simulator's; `run` refuses a source of another size.
    pub width: Option<usize>,
    /// Image height, rows: as `width`.
    pub height: Option<usize>,
    /// Frames per second: the simulator's; the rate `run` asks V4L2 cameras for (whole).
    pub fps: Option<f64>,
    /// The sensor's vertical blanking, rows (simulator).
    pub v_blank_rows: Option<usize>,
    /// `run --format` (V4L2 pixel format).
    pub format: Option<String>,
    /// `run --exposure-us`.
    pub exposure_us: Option<f64>,
    /// `run --gain`.
    pub gain: Option<i64>,
    /// `run --controls`.
    pub controls: Option<String>,
    /// `run --depth`.
    pub depth: Option<String>,
    /// `run --max-skew-us`.
    pub max_skew_us: Option<u64>,
}

/// `[matcher]`: the simulator's line buffer (the band and the rows matched are the sensor's
/// own, found at lock-on and in its measured counts).
#[derive(Clone, Debug, Default, PartialEq, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Matcher {
    /// Raw row pairs buffered before the sensor (simulator).
    pub line_buffer: Option<usize>,
}

/// `[weld]`.
#[derive(Clone, Debug, Default, PartialEq, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Weld {
    /// `run --spec`: a standard or a spec file.
    pub spec: Option<String>,
    /// `run --travel-mm-s`.
    pub travel_mm_s: Option<f64>,
    /// `run --behind`, mm.
    pub behind_mm: Option<f32>,
    /// `run --slab`, mm.
    pub slab_mm: Option<f32>,
    /// `run --smooth`, frames.
    pub smooth_frames: Option<usize>,
    /// `run --band-below`, mm.
    pub band_below_mm: Option<f64>,
    /// `run --band-above`, mm.
    pub band_above_mm: Option<f64>,
    /// `run --pool-level`: a grey level 0..255 or `"auto"`.
    #[serde(default, deserialize_with = "pool_level")]
    pub pool_level: Option<Level>,
    /// `run --glare`: a grey level 0..255 or `"auto"`.
    #[serde(default, deserialize_with = "glare")]
    pub glare: Option<Level>,
}

fn pool_level<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<Level>, D::Error> {
    level(d, "weld.pool_level")
}

fn glare<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<Level>, D::Error> {
    level(d, "weld.glare")
}

/// A grey level key `key`: a number 0..255 or `"auto"`.
fn level<'de, D: serde::Deserializer<'de>>(d: D, key: &str) -> Result<Option<Level>, D::Error> {
    #[derive(serde::Deserialize)]
    #[serde(untagged)]
    enum Key {
        Number(i64),
        Word(String),
    }
    let bad =
        || serde::de::Error::custom(format!("{key}: expected \"auto\" or a grey level 0..255"));
    match <Key as serde::Deserialize>::deserialize(d).map_err(|_| bad())? {
        Key::Number(n) => u8::try_from(n)
            .map(|v| Some(Level::Fixed(v)))
            .map_err(|_| bad()),
        Key::Word(w) => w.parse().map(Some).map_err(|_| bad()),
    }
}

/// `[link]`.
#[derive(Clone, Debug, Default, PartialEq, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Link {
    /// `run --uart`.
    pub uart: Option<PathBuf>,
    /// `run --baud`; the simulator's UART.
    pub baud: Option<u32>,
    /// `run --can`; with it the simulator models classic CAN instead of the UART.
    pub can: Option<String>,
    /// `run --can-fd`.
    pub can_fd: Option<bool>,
    /// `run --can-bitrate`; the simulator's CAN.
    pub can_bitrate: Option<u32>,
    /// `run --can-data-bitrate`.
    pub can_data_bitrate: Option<u32>,
    /// `run --can-ids`.
    pub can_ids: Option<String>,
}

impl Config {
    /// Read and check `path`.
    pub fn load(path: &Path) -> Result<Self, Error> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| Error::file(path, format!("cannot read: {e}")))?;
        Self::parse(&text, path)
    }

    /// Parse and check `text`, the contents of `path` (which names errors and anchors relative
    /// paths).
    pub fn parse(text: &str, path: &Path) -> Result<Self, Error> {
        let mut c: Config = toml::from_str(text).map_err(|e| {
            let line = e.span().map(|s| 1 + text[..s.start].matches('\n').count());
            let msg = e.message().lines().next().unwrap_or("invalid TOML");
            match line {
                Some(n) => Error::file(path, format!("line {n}: {msg}")),
                None => Error::file(path, msg),
            }
        })?;
        c.check().map_err(|e| Error::file(path, e))?;
        let dir = path.parent().unwrap_or(Path::new(""));
        if let Some(calib) = c.camera.calib.as_mut().filter(|p| p.is_relative()) {
            *calib = dir.join(&*calib);
        }
        if let Some(spec) = c.weld.spec.as_mut() {
            let file = dir.join(&*spec);
            if Path::new(spec).is_relative() && file.is_file() {
                *spec = file.to_string_lossy().into_owned();
            }
        }
        Ok(c)
    }

    fn check(&self) -> Result<(), String> {
        let positive = |v: Option<f64>| v.is_none_or(|v| v.is_finite() && v > 0.0);
        let counts = [
            ("camera.width", self.camera.width),
            ("camera.height", self.camera.height),
            ("matcher.line_buffer", self.matcher.line_buffer),
        ];
        if let Some((key, _)) = counts.iter().find(|(_, v)| *v == Some(0)) {
            return Err(format!("{key}: must be at least 1"));
        }
        let rates = [
            ("camera.fps", self.camera.fps),
            ("weld.travel_mm_s", self.weld.travel_mm_s),
            ("camera.exposure_us", self.camera.exposure_us),
        ];
        if let Some((key, _)) = rates.iter().find(|(_, v)| !positive(*v)) {
            return Err(format!("{key}: must be a positive number"));
        }
        let bits = [
            ("link.baud", self.link.baud),
            ("link.can_bitrate", self.link.can_bitrate),
            ("link.can_data_bitrate", self.link.can_data_bitrate),
        ];
        if let Some((key, _)) = bits.iter().find(|(_, v)| *v == Some(0)) {
            return Err(format!("{key}: must be a positive bit rate"));
        }
        Ok(())
    }

    /// The camera's size when the file gives both.
    pub fn size(&self) -> Option<(usize, usize)> {
        self.camera.width.zip(self.camera.height)
    }

    /// The frame rate to ask V4L2 cameras for: a whole number.
    pub fn whole_fps(&self, path: &Path) -> Result<Option<u32>, Error> {
        match self.camera.fps {
            None => Ok(None),
            Some(f) if f.fract() == 0.0 && f <= f64::from(u32::MAX) => Ok(Some(f as u32)),
            Some(f) => Err(Error::file(
                path,
                format!("camera.fps: {f}: run asks cameras for whole frames per second"),
            )),
        }
    }
}

/// Whether option `id` (the field's name) was given on the command line, not defaulted.
pub fn given(m: &clap::ArgMatches, id: &str) -> bool {
    m.value_source(id) == Some(clap::parser::ValueSource::CommandLine)
}

/// Set `field` from the file's `value` unless option `id` was given on the command line.
pub fn merge<T: Clone>(m: &clap::ArgMatches, id: &str, field: &mut T, value: Option<&T>) {
    if let Some(v) = value.filter(|_| !given(m, id)) {
        *field = v.clone();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn relative_paths_are_the_files_and_bad_values_are_named() {
        let dir = std::env::temp_dir().join(format!("ws-config-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("spec.toml"), "standard = \"iso5817:C:8\"\n").unwrap();
        let path = dir.join("sensor.toml");
        let text = "[camera]\ncalib = \"rig.yml\"\n[weld]\nspec = \"spec.toml\"\n";
        let c = Config::parse(text, &path).unwrap();
        assert_eq!(c.camera.calib, Some(dir.join("rig.yml")));
        assert_eq!(
            c.weld.spec,
            Some(dir.join("spec.toml").to_string_lossy().into())
        );
        // A standard stays a standard.
        let c = Config::parse("[weld]\nspec = \"iso5817:B:10\"\n", &path).unwrap();
        assert_eq!(c.weld.spec.as_deref(), Some("iso5817:B:10"));
        for (text, says) in [
            (
                "[camera]\nfps = -30\n",
                "camera.fps: must be a positive number",
            ),
            ("[camera]\nwidth = 0\n", "camera.width: must be at least 1"),
            (
                "[link]\nbaud = 0\n",
                "link.baud: must be a positive bit rate",
            ),
            ("[link]\nbaud = \"fast\"\n", "line 2: invalid type"),
            ("[lnik]\n", "line 1: unknown field `lnik`"),
            (
                "[weld]\npool_level = 300\n",
                "line 2: weld.pool_level: expected \"auto\" or a grey level 0..255",
            ),
            (
                "[weld]\nglare = \"bright\"\n",
                "line 2: weld.glare: expected \"auto\" or a grey level 0..255",
            ),
        ] {
            let e = Config::parse(text, &path).unwrap_err().to_string();
            assert!(
                e.contains("sensor.toml") && e.contains(says),
                "{text:?}: {e}"
            );
        }
        let c = Config::parse("[weld]\npool_level = 180\nglare = \"auto\"\n", &path).unwrap();
        assert_eq!(
            (c.weld.pool_level, c.weld.glare),
            (Some(Level::Fixed(180)), Some(Level::Auto))
        );
        let c = Config::parse("[camera]\nfps = 29.97\n", &path).unwrap();
        assert!(c.whole_fps(&path).is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
