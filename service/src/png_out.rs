//! Writing 8-bit PNG images for people: grayscale masks and renders, RGB overlays.

use std::path::Path;

use anyhow::{Context, Result};

pub fn write_gray(path: &Path, width: u32, height: u32, pixels: &[u8]) -> Result<()> {
    write(path, width, height, png::ColorType::Grayscale, pixels)
}

pub fn write_rgb(path: &Path, width: u32, height: u32, pixels: &[u8]) -> Result<()> {
    write(path, width, height, png::ColorType::Rgb, pixels)
}

fn write(path: &Path, width: u32, height: u32, color: png::ColorType, pixels: &[u8]) -> Result<()> {
    let bytes = encode(width, height, color, pixels).with_context(|| format!("cannot write {}", path.display()))?;
    std::fs::write(path, bytes).with_context(|| format!("cannot write {}", path.display()))
}

/// The PNG bytes of 8-bit grey or RGB pixels (for answers that carry an image).
pub fn encode(width: u32, height: u32, color: png::ColorType, pixels: &[u8]) -> Result<Vec<u8>> {
    let mut bytes = Vec::new();
    let mut encoder = png::Encoder::new(&mut bytes, width, height);
    encoder.set_color(color);
    encoder.set_depth(png::BitDepth::Eight);
    let mut writer = encoder.write_header()?;
    writer.write_image_data(pixels)?;
    writer.finish()?;
    Ok(bytes)
}
