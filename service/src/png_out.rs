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
    let file = std::fs::File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
    let mut encoder = png::Encoder::new(std::io::BufWriter::new(file), width, height);
    encoder.set_color(color);
    encoder.set_depth(png::BitDepth::Eight);
    let mut writer = encoder.write_header().with_context(|| format!("cannot write {}", path.display()))?;
    writer.write_image_data(pixels).with_context(|| format!("cannot write {}", path.display()))?;
    writer.finish().with_context(|| format!("cannot write {}", path.display()))
}
