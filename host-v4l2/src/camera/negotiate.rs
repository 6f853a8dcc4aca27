//! Choosing a capture format from what a device offers.

use super::format::PixelFormat;
use crate::Error;

/// One format a device offers: its code and its discrete frame sizes (empty: any size the
/// driver takes, a stepwise range).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Offer {
    /// Four-character code.
    pub fourcc: [u8; 4],
    /// Discrete sizes, px.
    pub sizes: Vec<(u32, u32)>,
}

/// What `run` asks for: a size, and a format unless any will do.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Want {
    /// Width, px.
    pub width: u32,
    /// Height, px.
    pub height: u32,
    /// A format, or the first weldstereo takes in [`PixelFormat::ALL`]'s order.
    pub format: Option<PixelFormat>,
}

/// The format to set, or an error that lists everything the device offers.
///
/// ```
/// use weldstereo_host::camera::format::PixelFormat;
/// use weldstereo_host::camera::negotiate::{choose, Offer, Want};
/// let offers = [
///     Offer { fourcc: *b"MJPG", sizes: vec![(1280, 720)] },
///     Offer { fourcc: *b"YUYV", sizes: vec![(640, 480), (1280, 720)] },
/// ];
/// let want = Want { width: 640, height: 480, format: None };
/// assert_eq!(choose("/dev/video0", &offers, want).unwrap(), PixelFormat::Yuyv);
/// let err = choose("/dev/video0", &offers, Want { width: 800, height: 600, format: None });
/// assert!(err.unwrap_err().0.contains("YUYV 640x480, 1280x720"));
/// ```
pub fn choose(device: &str, offers: &[Offer], want: Want) -> Result<PixelFormat, Error> {
    let fits = |o: &Offer| o.sizes.is_empty() || o.sizes.contains(&(want.width, want.height));
    let candidates: Vec<PixelFormat> = match want.format {
        Some(f) => vec![f],
        None => PixelFormat::ALL.to_vec(),
    };
    for f in candidates {
        if offers.iter().any(|o| o.fourcc == f.fourcc() && fits(o)) {
            return Ok(f);
        }
    }
    let listed: Vec<String> = offers
        .iter()
        .map(|o| {
            let sizes: Vec<String> = o.sizes.iter().map(|(w, h)| format!("{w}x{h}")).collect();
            let name = String::from_utf8_lossy(&o.fourcc).trim_end().to_string();
            if sizes.is_empty() {
                format!("{name} any size")
            } else {
                format!("{name} {}", sizes.join(", "))
            }
        })
        .collect();
    let asked = want
        .format
        .map_or("GREY, Y10, Y16 or YUYV".into(), |f| f.name());
    Err(Error(format!(
        "{device}: no {asked} at {}x{}; the device offers: {}",
        want.width,
        want.height,
        if listed.is_empty() {
            "nothing".into()
        } else {
            listed.join("; ")
        }
    )))
}
