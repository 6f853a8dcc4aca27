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

/// Read a PNG or PGM/PPM (8 or 16 bit, grey or colour) as 8-bit grey.
/// 16-bit samples keep their top 8 bits; colour becomes BT.601 luma.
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
        DynamicImage::ImageLuma16(b) => b.pixels().map(|p| (p.0[0] >> 8) as u8).collect(),
        DynamicImage::ImageLumaA16(b) => b.pixels().map(|p| (p.0[0] >> 8) as u8).collect(),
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
            rgb.pixels()
                .map(|p| {
                    let [r, g, b] = p.0.map(|v| u32::from(v >> 8));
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
