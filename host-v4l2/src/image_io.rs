//! Reading images as 8-bit grey, and writing 16-bit and colour PNGs.

use crate::error::Error;
use image::{DynamicImage, ImageBuffer, Luma, Rgb};
use std::path::Path;

/// An 8-bit grey image, rows top to bottom.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Grey {
    /// Width in pixels.
    pub width: usize,
    /// Height in rows.
    pub height: usize,
    /// `width * height` pixels.
    pub pixels: Vec<u8>,
}

impl Grey {
    /// Row `y`.
    pub fn row(&self, y: usize) -> &[u8] {
        &self.pixels[y * self.width..(y + 1) * self.width]
    }
}

/// BT.601 luma in fixed point, the weights OpenCV's `COLOR_RGB2GRAY` uses.
fn luma(r: u32, g: u32, b: u32) -> u8 {
    ((r * 4899 + g * 9617 + b * 1868 + (1 << 13)) >> 14) as u8
}

/// Bits to drop so that the largest sample fits 8 bits: 10-bit data in a 16-bit container
/// (largest value below 1024) is shifted by 2, full 16-bit data by 8.
fn shift_for(max: u16) -> u32 {
    (16 - max.leading_zeros()).saturating_sub(8)
}

/// Read a PNG or PGM/PPM (8 or 16 bit, grey or colour) as 8-bit grey.
/// 16-bit samples are scaled down by the bit depth they actually use (see [`shift_for`]), so
/// 10- and 12-bit sensor data keep their contrast; colour becomes BT.601 luma.
pub fn read_grey(path: &Path) -> Result<Grey, Error> {
    let img = image::ImageReader::open(path)
        .map_err(|e| Error::file(path, format!("cannot open: {e}")))?
        .with_guessed_format()
        .map_err(|e| Error::file(path, format!("cannot read: {e}")))?
        .decode()
        .map_err(|e| Error::file(path, format!("not a readable PNG/PGM/PPM image: {e}")))?;
    let (width, height) = (img.width() as usize, img.height() as usize);
    if width == 0 || height == 0 {
        return Err(Error::file(path, "image is empty"));
    }
    let pixels = match img {
        DynamicImage::ImageLuma8(b) => b.into_raw(),
        DynamicImage::ImageLumaA8(b) => b.pixels().map(|p| p.0[0]).collect(),
        DynamicImage::ImageLuma16(b) => {
            let s = shift_for(b.pixels().map(|p| p.0[0]).max().unwrap_or(0));
            b.pixels().map(|p| (p.0[0] >> s).min(255) as u8).collect()
        }
        DynamicImage::ImageLumaA16(b) => {
            let s = shift_for(b.pixels().map(|p| p.0[0]).max().unwrap_or(0));
            b.pixels().map(|p| (p.0[0] >> s).min(255) as u8).collect()
        }
        DynamicImage::ImageRgb8(b) => b
            .pixels()
            .map(|p| luma(p.0[0].into(), p.0[1].into(), p.0[2].into()))
            .collect(),
        DynamicImage::ImageRgba8(b) => b
            .pixels()
            .map(|p| luma(p.0[0].into(), p.0[1].into(), p.0[2].into()))
            .collect(),
        other => {
            let rgb = other.to_rgb16();
            let s = shift_for(rgb.pixels().flat_map(|p| p.0).max().unwrap_or(0));
            rgb.pixels()
                .map(|p| {
                    let [r, g, b] = p.0.map(|v| u32::from(v >> s).min(255));
                    luma(r, g, b)
                })
                .collect()
        }
    };
    Ok(Grey {
        width,
        height,
        pixels,
    })
}

/// Write 8-bit grey pixels as PNG or PGM (by the file's extension).
pub fn write_grey(path: &Path, img: &Grey) -> Result<(), Error> {
    let buf: ImageBuffer<Luma<u8>, _> =
        ImageBuffer::from_raw(img.width as u32, img.height as u32, img.pixels.clone())
            .ok_or_else(|| Error::file(path, "pixel buffer does not match the size"))?;
    buf.save(path)
        .map_err(|e| Error::file(path, format!("cannot write: {e}")))
}

/// Write a 16-bit grey PNG.
pub fn write_png16(
    path: &Path,
    width: usize,
    height: usize,
    values: Vec<u16>,
) -> Result<(), Error> {
    let buf: ImageBuffer<Luma<u16>, _> = ImageBuffer::from_raw(width as u32, height as u32, values)
        .ok_or_else(|| Error::file(path, "value buffer does not match the size"))?;
    buf.save_with_format(path, image::ImageFormat::Png)
        .map_err(|e| Error::file(path, format!("cannot write: {e}")))
}

/// Write an 8-bit RGB PNG.
pub fn write_rgb(path: &Path, width: usize, height: usize, rgb: Vec<u8>) -> Result<(), Error> {
    let buf: ImageBuffer<Rgb<u8>, _> = ImageBuffer::from_raw(width as u32, height as u32, rgb)
        .ok_or_else(|| Error::file(path, "pixel buffer does not match the size"))?;
    buf.save_with_format(path, image::ImageFormat::Png)
        .map_err(|e| Error::file(path, format!("cannot write: {e}")))
}

/// Write an 8-bit RGB PNG scaled by `scale` (at most 1: 0.5 halves each side, averaging).
pub fn write_rgb_scaled(
    path: &Path,
    width: usize,
    height: usize,
    rgb: Vec<u8>,
    scale: f32,
) -> Result<(), Error> {
    let buf: ImageBuffer<Rgb<u8>, _> = ImageBuffer::from_raw(width as u32, height as u32, rgb)
        .ok_or_else(|| Error::file(path, "pixel buffer does not match the size"))?;
    let (w, h) = (
        ((width as f32 * scale).round() as u32).max(1),
        ((height as f32 * scale).round() as u32).max(1),
    );
    let out = if (w, h) == (width as u32, height as u32) {
        buf
    } else {
        image::imageops::resize(&buf, w, h, image::imageops::FilterType::Triangle)
    };
    out.save_with_format(path, image::ImageFormat::Png)
        .map_err(|e| Error::file(path, format!("cannot write: {e}")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sixteen_bit_images_keep_their_contrast() {
        let dir = std::env::temp_dir().join(format!("weldstereo-img-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        // 10-bit data in a 16-bit PNG: 0..=1023 must map to 0..=255, not to 0..=3.
        let p = dir.join("ten.png");
        write_png16(&p, 4, 1, vec![0, 256, 512, 1023]).unwrap();
        assert_eq!(read_grey(&p).unwrap().pixels, vec![0, 64, 128, 255]);
        // Full 16-bit range keeps the top byte.
        let p = dir.join("full.png");
        write_png16(&p, 2, 1, vec![0x1234, 0xffff]).unwrap();
        assert_eq!(read_grey(&p).unwrap().pixels, vec![0x12, 0xff]);
        // Colour becomes BT.601 luma.
        let p = dir.join("rgb.png");
        write_rgb(&p, 2, 1, vec![255, 0, 0, 0, 0, 255]).unwrap();
        assert_eq!(read_grey(&p).unwrap().pixels, vec![76, 29]);
        // PGM reads too.
        let p = dir.join("g.pgm");
        write_grey(
            &p,
            &Grey {
                width: 2,
                height: 1,
                pixels: vec![7, 200],
            },
        )
        .unwrap();
        assert_eq!(read_grey(&p).unwrap().pixels, vec![7, 200]);
    }
}
