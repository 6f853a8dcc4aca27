//! Camera controls from the command line: manual exposure and gain (the arc is bright; auto
//! exposure ruins weld images), and any other V4L2 control by name or id.

use crate::Error;

/// `V4L2_CID_EXPOSURE_AUTO`.
pub const EXPOSURE_AUTO: u32 = 0x009a_0901;
/// `V4L2_CID_EXPOSURE_ABSOLUTE`, in units of 100 µs.
pub const EXPOSURE_ABSOLUTE: u32 = 0x009a_0902;
/// `V4L2_CID_AUTOGAIN`.
pub const AUTOGAIN: u32 = 0x0098_0912;
/// `V4L2_CID_GAIN`.
pub const GAIN: u32 = 0x0098_0913;
/// `V4L2_EXPOSURE_MANUAL`, a value of [`EXPOSURE_AUTO`].
pub const EXPOSURE_MANUAL: i64 = 1;

const NAMED: [(&str, u32); 8] = [
    ("exposure_auto", EXPOSURE_AUTO),
    ("exposure_absolute", EXPOSURE_ABSOLUTE),
    ("autogain", AUTOGAIN),
    ("gain", GAIN),
    ("brightness", 0x0098_0900),
    ("contrast", 0x0098_0901),
    ("gamma", 0x0098_0910),
    ("power_line_frequency", 0x0098_0918),
];

/// One control to set: its id and value.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Setting {
    /// V4L2 control id.
    pub id: u32,
    /// Value.
    pub value: i64,
    /// The name it was given by, for messages.
    pub name: &'static str,
}

/// The controls for `--exposure-us`, `--gain` and `--controls NAME=VALUE,...` (a name from the
/// table above or a hex id like `0x009a0902`). A manual exposure turns auto exposure off first;
/// a gain turns auto gain off.
///
/// ```
/// use weldstereo_host::camera::controls::{settings, EXPOSURE_ABSOLUTE, EXPOSURE_AUTO};
/// let s = settings(Some(2_000.0), None, "gamma=100").unwrap();
/// assert_eq!((s[0].id, s[0].value), (EXPOSURE_AUTO, 1));
/// assert_eq!((s[1].id, s[1].value), (EXPOSURE_ABSOLUTE, 20)); // 100 µs units
/// assert_eq!(s[2].name, "gamma");
/// assert!(settings(None, None, "shutter=3").is_err());
/// assert!(settings(Some(-5.0), None, "").is_err());
/// ```
pub fn settings(
    exposure_us: Option<f64>,
    gain: Option<i64>,
    extra: &str,
) -> Result<Vec<Setting>, Error> {
    let mut out = Vec::new();
    if let Some(us) = exposure_us {
        if !(us.is_finite() && us >= 100.0) {
            return Err(Error(format!(
                "--exposure-us: {us} is not an exposure (at least 100 µs)"
            )));
        }
        out.push(named("exposure_auto", EXPOSURE_MANUAL));
        out.push(named("exposure_absolute", (us / 100.0).round() as i64));
    }
    if let Some(g) = gain {
        out.push(named("autogain", 0));
        out.push(named("gain", g));
    }
    for item in extra.split(',').map(str::trim).filter(|s| !s.is_empty()) {
        let (name, value) = item
            .split_once('=')
            .ok_or_else(|| Error(format!("--controls: '{item}' is not NAME=VALUE")))?;
        let value: i64 = value
            .trim()
            .parse()
            .map_err(|_| Error(format!("--controls: '{item}': the value is not an integer")))?;
        let name = name.trim();
        let setting = match NAMED.iter().find(|(n, _)| *n == name) {
            Some((n, id)) => Setting {
                id: *id,
                value,
                name: n,
            },
            None => {
                let id = name
                    .strip_prefix("0x")
                    .and_then(|h| u32::from_str_radix(h, 16).ok())
                    .ok_or_else(|| {
                        let known: Vec<&str> = NAMED.iter().map(|(n, _)| *n).collect();
                        Error(format!(
                            "--controls: unknown control '{name}' (known: {}, or a hex id)",
                            known.join(", ")
                        ))
                    })?;
                Setting {
                    id,
                    value,
                    name: "control",
                }
            }
        };
        out.push(setting);
    }
    Ok(out)
}

fn named(name: &'static str, value: i64) -> Setting {
    let id = NAMED
        .iter()
        .find(|(n, _)| *n == name)
        .map_or(0, |(_, id)| *id);
    Setting { id, value, name }
}
