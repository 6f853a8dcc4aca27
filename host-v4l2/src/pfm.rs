//! Portable Float Map, as Middlebury writes disparities: grey `Pf`, float32, rows bottom first,
//! a negative scale for little-endian, `inf` for unknown.

use crate::error::Error;
use std::path::Path;

/// A float image, rows top to bottom (the file's bottom-first order is undone on reading).
#[derive(Debug, Clone, PartialEq)]
pub struct FloatImage {
    /// Width in pixels.
    pub width: usize,
    /// Height in rows.
    pub height: usize,
    /// `width * height` values, top row first.
    pub values: Vec<f32>,
}

/// Parse PFM bytes; `name` is used in error messages.
pub fn parse(bytes: &[u8], name: &str) -> Result<FloatImage, Error> {
    let err = |what: &str| Error(format!("{name}: {what}"));
    let mut fields = Vec::new();
    let mut pos = 0;
    while fields.len() < 4 {
        while pos < bytes.len() && bytes[pos].is_ascii_whitespace() {
            pos += 1;
        }
        let start = pos;
        while pos < bytes.len() && !bytes[pos].is_ascii_whitespace() {
            pos += 1;
        }
        if start == pos {
            return Err(err("truncated PFM header"));
        }
        fields.push(String::from_utf8_lossy(&bytes[start..pos]).into_owned());
    }
    pos += 1; // the single whitespace byte after the scale
    match fields[0].as_str() {
        "Pf" => {}
        "PF" => {
            return Err(err(
                "colour PFM (PF) is not a disparity map; expected grey Pf",
            ))
        }
        _ => return Err(err("not a PFM file (expected header Pf)")),
    }
    let dim = |s: &str, what: &str| {
        s.parse::<usize>()
            .ok()
            .filter(|&v| v > 0 && v <= 1 << 16)
            .ok_or_else(|| err(&format!("bad {what} '{s}' in PFM header")))
    };
    let width = dim(&fields[1], "width")?;
    let height = dim(&fields[2], "height")?;
    let scale: f32 = fields[3]
        .parse()
        .map_err(|_| err(&format!("bad scale '{}' in PFM header", fields[3])))?;
    let little = scale < 0.0;
    let need = width * height * 4;
    let data = bytes.get(pos..pos + need).ok_or_else(|| {
        err(&format!(
            "PFM data truncated: {} bytes, need {need}",
            bytes.len().saturating_sub(pos)
        ))
    })?;
    let mut values = vec![0f32; width * height];
    for (i, chunk) in data.chunks_exact(4).enumerate() {
        let b = [chunk[0], chunk[1], chunk[2], chunk[3]];
        let v = if little {
            f32::from_le_bytes(b)
        } else {
            f32::from_be_bytes(b)
        };
        let (y_file, x) = (i / width, i % width);
        values[(height - 1 - y_file) * width + x] = v;
    }
    Ok(FloatImage {
        width,
        height,
        values,
    })
}

/// Read a PFM file.
pub fn read(path: &Path) -> Result<FloatImage, Error> {
    let bytes = std::fs::read(path).map_err(|e| Error::file(path, format!("cannot read: {e}")))?;
    parse(&bytes, &path.display().to_string())
}

/// Encode a PFM (little-endian, bottom row first).
pub fn encode(img: &FloatImage) -> Vec<u8> {
    let mut out = format!("Pf\n{} {}\n-1.0\n", img.width, img.height).into_bytes();
    out.reserve(img.values.len() * 4);
    for row in img.values.chunks_exact(img.width).rev() {
        for v in row {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    out
}

/// Write a PFM file.
pub fn write(path: &Path, img: &FloatImage) -> Result<(), Error> {
    std::fs::write(path, encode(img)).map_err(|e| Error::file(path, format!("cannot write: {e}")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_keeps_top_row_first_and_inf() {
        let img = FloatImage {
            width: 3,
            height: 2,
            values: vec![1.0, 2.5, f32::INFINITY, 4.0, 5.0, 6.0],
        };
        let bytes = encode(&img);
        // Bottom row first in the file.
        let body = &bytes[bytes.len() - 24..];
        assert_eq!(f32::from_le_bytes(body[0..4].try_into().unwrap()), 4.0);
        assert_eq!(parse(&bytes, "t").unwrap(), img);
    }

    #[test]
    fn big_endian_and_bad_headers() {
        let mut b = b"Pf\n1 1\n1.0\n".to_vec();
        b.extend_from_slice(&3.0f32.to_be_bytes());
        assert_eq!(parse(&b, "t").unwrap().values, vec![3.0]);
        assert!(parse(b"PF\n1 1\n-1\n", "t")
            .unwrap_err()
            .0
            .contains("colour"));
        assert!(parse(b"P5\n1 1\n255\n", "t")
            .unwrap_err()
            .0
            .contains("not a PFM"));
        assert!(parse(b"Pf\n0 1\n-1\n", "t")
            .unwrap_err()
            .0
            .contains("bad width"));
        assert!(parse(b"Pf\n1", "t").unwrap_err().0.contains("truncated"));
    }
}
