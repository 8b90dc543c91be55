//! Golden-image comparison with tolerant metrics (software and hardware rasterisers differ
//! at edges). On a mismatch the actual image and a difference image are written next to the
//! golden and their paths printed; `BLESS=1` rewrites goldens deliberately.

use std::path::{Path, PathBuf};

/// How two 8-bit masks (0 / non-zero) are compared.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Metric {
    /// Intersection over union of the covered pixels must be at least this.
    SilhouetteIou(f64),
    /// Pixels set in only one of the two, over the pixels set in either, at most this.
    EdgeMismatch(f64),
}

impl Metric {
    /// The metric's value and whether it passes.
    pub fn evaluate(&self, golden: &[u8], actual: &[u8]) -> (f64, bool) {
        let (mut both, mut either, mut only) = (0usize, 0usize, 0usize);
        for (&g, &a) in golden.iter().zip(actual) {
            let (g, a) = (g != 0, a != 0);
            both += usize::from(g && a);
            either += usize::from(g || a);
            only += usize::from(g != a);
        }
        match *self {
            Metric::SilhouetteIou(min) => {
                let iou = if either == 0 { 1.0 } else { both as f64 / either as f64 };
                (iou, iou >= min)
            }
            Metric::EdgeMismatch(max) => {
                let mismatch = if either == 0 { 0.0 } else { only as f64 / either as f64 };
                (mismatch, mismatch <= max)
            }
        }
    }
}

pub fn golden_dir() -> PathBuf {
    super::workspace_root().join("tests/golden")
}

pub fn write_gray_png(path: &Path, width: u32, height: u32, pixels: &[u8]) {
    write_png(path, width, height, png::ColorType::Grayscale, pixels);
}

fn write_png(path: &Path, width: u32, height: u32, color: png::ColorType, pixels: &[u8]) {
    let file = std::fs::File::create(path).unwrap_or_else(|e| panic!("cannot create {}: {e}", path.display()));
    let mut encoder = png::Encoder::new(std::io::BufWriter::new(file), width, height);
    encoder.set_color(color);
    encoder.set_depth(png::BitDepth::Eight);
    let mut writer = encoder.write_header().unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    writer.write_image_data(pixels).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
}

/// Reads an 8-bit grayscale PNG: (width, height, pixels).
pub fn read_gray_png(path: &Path) -> Option<(u32, u32, Vec<u8>)> {
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).ok()?));
    let mut reader = decoder.read_info().ok()?;
    let mut pixels = vec![0; reader.output_buffer_size()?];
    let info = reader.next_frame(&mut pixels).ok()?;
    if info.color_type != png::ColorType::Grayscale || info.bit_depth != png::BitDepth::Eight {
        return None;
    }
    pixels.truncate(info.buffer_size());
    Some((info.width, info.height, pixels))
}

/// Compares `actual` with `tests/golden/<name>.png`; panics with the paths of the written
/// actual and difference images when the metric fails.
pub fn check(name: &str, width: u32, height: u32, actual: &[u8], metric: Metric) {
    check_in(&golden_dir(), name, width, height, actual, metric);
}

/// [`check`] against the goldens in `dir`.
pub fn check_in(dir: &Path, name: &str, width: u32, height: u32, actual: &[u8], metric: Metric) {
    let golden_path = dir.join(format!("{name}.png"));
    if std::env::var_os("BLESS").is_some_and(|v| v == "1") {
        std::fs::create_dir_all(dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
        write_gray_png(&golden_path, width, height, actual);
        return;
    }
    let Some((gw, gh, golden)) = read_gray_png(&golden_path) else {
        panic!("golden {} is missing or unreadable; run with BLESS=1 to create it", golden_path.display());
    };
    assert_eq!((gw, gh), (width, height), "{name}: golden is {gw}×{gh}, actual {width}×{height}");
    let (value, passes) = metric.evaluate(&golden, actual);
    if !passes {
        let actual_path = dir.join(format!("{name}-actual.png"));
        let difference_path = dir.join(format!("{name}-difference.png"));
        write_gray_png(&actual_path, width, height, actual);
        // Red: only in the golden; green: only in the actual; gray: in both.
        let difference: Vec<u8> = golden
            .iter()
            .zip(actual)
            .flat_map(|(&g, &a)| match (g != 0, a != 0) {
                (true, true) => [128, 128, 128],
                (true, false) => [255, 0, 0],
                (false, true) => [0, 255, 0],
                (false, false) => [0, 0, 0],
            })
            .collect();
        write_png(&difference_path, width, height, png::ColorType::Rgb, &difference);
        panic!(
            "{name}: {metric:?} gives {value:.4}; wrote {} and {}",
            actual_path.display(),
            difference_path.display()
        );
    }
}

/// The mask moved by (dx, dy) pixels, zero-filled.
pub fn shifted(pixels: &[u8], width: u32, height: u32, dx: i32, dy: i32) -> Vec<u8> {
    let (w, h) = (width as i32, height as i32);
    (0..h)
        .flat_map(|y| (0..w).map(move |x| (x - dx, y - dy)))
        .map(|(x, y)| if x < 0 || y < 0 || x >= w || y >= h { 0 } else { pixels[(y * w + x) as usize] })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_mismatch_writes_the_actual_and_difference_images_beside_the_golden() {
        let dir = tempfile::tempdir().expect("tempdir");
        let (w, h) = (40, 30);
        let golden: Vec<u8> = (0..w * h)
            .map(|i| if (10..30).contains(&(i % w)) && (5..25).contains(&(i / w)) { 255 } else { 0 })
            .collect();
        write_gray_png(&dir.path().join("square.png"), w, h, &golden);
        check_in(dir.path(), "square", w, h, &golden, Metric::SilhouetteIou(0.99));
        let moved = shifted(&golden, w, h, 3, 0);
        let failure =
            std::panic::catch_unwind(|| check_in(dir.path(), "square", w, h, &moved, Metric::SilhouetteIou(0.99)));
        let message = *failure.expect_err("a 3-pixel shift fails").downcast::<String>().expect("message");
        for file in ["square-actual.png", "square-difference.png"] {
            assert!(dir.path().join(file).is_file(), "{file} written");
            assert!(message.contains(file), "{message}");
        }
        assert_eq!(read_gray_png(&dir.path().join("square-actual.png")).map(|(_, _, p)| p), Some(moved));
    }
}
