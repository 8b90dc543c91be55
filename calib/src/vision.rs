//! Image edges and their distance transform with OpenCV: the observation side of the
//! Chamfer score (after Vicente et al. 2017: 3×3 blur, Canny, L2 distance transform with a
//! 5×5 mask, clamped to 255; their Canny thresholds were 65/195, ours are lower: see
//! [`EdgeOptions`]).

use opencv::core::{self, Mat, Size};
use opencv::imgproc;
use opencv::prelude::*;

use bodyschema_renderer::DistanceImage;

/// An 8-bit image, row-major: 1 channel (gray) or 3 (RGB).
#[derive(Debug, Clone, PartialEq)]
pub struct Image8 {
    /// Image width (pixels).
    pub width: u32,
    /// Image height (pixels).
    pub height: u32,
    /// Channels per pixel: 1 (gray) or 3 (RGB).
    pub channels: u32,
    /// The pixels, row-major, channels interleaved.
    pub data: Vec<u8>,
}

impl Image8 {
    /// A gray image, checked like [`Image8::checked`].
    pub fn gray(width: u32, height: u32, data: Vec<u8>) -> Result<Image8, VisionError> {
        Image8 { width, height, channels: 1, data }.checked()
    }

    /// Checks that the size and channel count agree with the data.
    pub fn checked(self) -> Result<Image8, VisionError> {
        if self.width == 0 || self.height == 0 {
            return Err(VisionError::Input(format!("image is empty ({}×{})", self.width, self.height)));
        }
        if self.channels != 1 && self.channels != 3 {
            return Err(VisionError::Input(format!("{} channels: expected 1 (gray) or 3 (RGB)", self.channels)));
        }
        let expected = self.width as usize * self.height as usize * self.channels as usize;
        if self.data.len() != expected {
            return Err(VisionError::Input(format!(
                "{}×{}×{} image needs {expected} bytes, got {}",
                self.width,
                self.height,
                self.channels,
                self.data.len()
            )));
        }
        Ok(self)
    }

    /// Luma (ITU-R BT.601 weights, as OpenCV's RGB→gray); gray images are returned as they are.
    pub fn to_gray(&self) -> Vec<u8> {
        if self.channels == 1 {
            return self.data.clone();
        }
        self.data
            .chunks_exact(3)
            .map(|p| (0.299 * p[0] as f32 + 0.587 * p[1] as f32 + 0.114 * p[2] as f32).round().min(255.0) as u8)
            .collect()
    }
}

/// Edge detection settings. The blur and the distance mask are the source authors'; the
/// Canny thresholds are lower than their 65/195. An edge starts only where the blurred
/// gradient (Sobel, L1) passes the high threshold, about three times the step's contrast:
/// 195 misses every step under about 65 grey levels, and a mid-grey hand against a wall
/// of a similar grey then shows almost none of its outline (the simulator's sets: the
/// fingers vanish and only the thumb and the wrist's dark joint remain). A fit to the edges
/// that remain is pulled off the truth. Tuning: docs/RESULTS.md#canny-thresholds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EdgeOptions {
    /// Blur with a 3×3 Gaussian before Canny.
    pub blur: bool,
    /// Canny's low hysteresis threshold: an edge continues where the gradient passes it.
    pub canny_low: f64,
    /// Canny's high threshold: an edge starts only where the gradient passes it.
    pub canny_high: f64,
    /// Exact Euclidean distance instead of the 5×5-mask approximation.
    pub precise_distance: bool,
}

impl Default for EdgeOptions {
    fn default() -> Self {
        EdgeOptions { blur: true, canny_low: 30.0, canny_high: 90.0, precise_distance: false }
    }
}

/// An error of the edge detection: bad input, or an OpenCV failure.
#[derive(Debug, thiserror::Error)]
pub enum VisionError {
    /// The image or the settings cannot work; the message says why.
    #[error("{0}")]
    Input(String),
    /// OpenCV failed.
    #[error("OpenCV: {0}")]
    OpenCv(#[from] opencv::Error),
}

fn gray_mat(width: u32, height: u32, data: &[u8]) -> Result<Mat, VisionError> {
    Ok(Mat::new_rows_cols_with_data(height as i32, width as i32, data)?.try_clone()?)
}

impl EdgeOptions {
    /// The thresholds are finite with 0 ≤ low ≤ high.
    pub fn checked(self) -> Result<EdgeOptions, VisionError> {
        let (low, high) = (self.canny_low, self.canny_high);
        if !(low.is_finite() && high.is_finite() && 0.0 <= low && low <= high) {
            return Err(VisionError::Input(format!(
                "Canny thresholds {low} and {high} must be finite with 0 ≤ low ≤ high"
            )));
        }
        Ok(self)
    }
}

/// Canny edges: 255 on an edge, 0 elsewhere.
pub fn edges(image: &Image8, options: &EdgeOptions) -> Result<Vec<u8>, VisionError> {
    let image = image.clone().checked()?;
    let options = options.checked()?;
    let gray = gray_mat(image.width, image.height, &image.to_gray())?;
    let source = if options.blur {
        let mut blurred = Mat::default();
        imgproc::gaussian_blur(&gray, &mut blurred, Size::new(3, 3), 0.0, 0.0, core::BORDER_DEFAULT)?;
        blurred
    } else {
        gray
    };
    let mut out = Mat::default();
    imgproc::canny(&source, &mut out, options.canny_low, options.canny_high, 3, false)?;
    Ok(out.data_bytes()?.to_vec())
}

/// A binary edge map, one bit per pixel (row-major, the first pixel in the lowest bit):
/// what a kept frame's distances are computed from again when a saved calibration goes on.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct EdgeMap {
    /// Image width (pixels).
    pub width: u32,
    /// Image height (pixels).
    pub height: u32,
    /// The bits, base64 in a saved state.
    #[serde(with = "base64_bits")]
    bits: Vec<u8>,
}

impl EdgeMap {
    /// The edge map of a mask (non-zero: edge), `width × height` values.
    pub fn from_mask(width: u32, height: u32, mask: &[u8]) -> Result<EdgeMap, VisionError> {
        if mask.len() != width as usize * height as usize {
            return Err(VisionError::Input(format!(
                "an edge mask of {width}×{height} needs as many values, got {}",
                mask.len()
            )));
        }
        let mut bits = vec![0u8; mask.len().div_ceil(8)];
        for (i, _) in mask.iter().enumerate().filter(|(_, v)| **v != 0) {
            bits[i / 8] |= 1 << (i % 8);
        }
        Ok(EdgeMap { width, height, bits })
    }

    /// The mask: 255 on an edge, 0 elsewhere; `None` when the bits do not fit the size (a
    /// damaged saved state).
    pub fn to_mask(&self) -> Option<Vec<u8>> {
        let pixels = self.width as usize * self.height as usize;
        (self.bits.len() == pixels.div_ceil(8))
            .then(|| (0..pixels).map(|i| if self.bits[i / 8] >> (i % 8) & 1 == 1 { 255 } else { 0 }).collect())
    }
}

mod base64_bits {
    use base64::Engine;
    use base64::engine::general_purpose::STANDARD;

    pub(super) fn serialize<S: serde::Serializer>(bits: &[u8], serializer: S) -> Result<S::Ok, S::Error> {
        serializer.serialize_str(&STANDARD.encode(bits))
    }

    pub(super) fn deserialize<'de, D: serde::Deserializer<'de>>(deserializer: D) -> Result<Vec<u8>, D::Error> {
        let text: String = serde::Deserialize::deserialize(deserializer)?;
        STANDARD.decode(text).map_err(serde::de::Error::custom)
    }
}

/// Each pixel's distance (pixels) to the nearest non-zero pixel of `edge_map`, clamped to 255;
/// 255 everywhere when there is no edge at all.
pub fn distance_transform(
    width: u32,
    height: u32,
    edge_map: &[u8],
    precise: bool,
) -> Result<DistanceImage, VisionError> {
    Image8::gray(width, height, edge_map.to_vec())?;
    if edge_map.iter().all(|&v| v == 0) {
        return DistanceImage::new(width, height, vec![DistanceImage::MAX; edge_map.len()])
            .map_err(|e| VisionError::Input(e.to_string()));
    }
    // OpenCV measures the distance to the nearest zero pixel: edges become the zeros.
    let inverted: Vec<u8> = edge_map.iter().map(|&v| if v == 0 { 255 } else { 0 }).collect();
    let source = gray_mat(width, height, &inverted)?;
    let mut distances = Mat::default();
    let mask = if precise { imgproc::DIST_MASK_PRECISE } else { 5 };
    imgproc::distance_transform(&source, &mut distances, imgproc::DIST_L2, mask, core::CV_32F)?;
    DistanceImage::new(width, height, distances.data_typed::<f32>()?.to_vec())
        .map_err(|e| VisionError::Input(e.to_string()))
}

/// Edges then their distance transform: what a camera image contributes to the score.
pub fn distance_to_edges(image: &Image8, options: &EdgeOptions) -> Result<DistanceImage, VisionError> {
    let edge_map = edges(image, options)?;
    distance_transform(image.width, image.height, &edge_map, options.precise_distance)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square_image() -> Image8 {
        let (w, h) = (64, 48);
        let data = (0..w * h)
            .map(|i| if (20..44).contains(&(i % w)) && (12..36).contains(&(i / w)) { 220 } else { 30 })
            .collect();
        Image8::gray(w, h, data).expect("image")
    }

    #[test]
    fn edges_trace_a_bright_square_and_distances_grow_away_from_it() {
        let image = square_image();
        let edge_map = edges(&image, &EdgeOptions::default()).expect("edges");
        let on_edge = |x: u32, y: u32| edge_map[(y * 64 + x) as usize] != 0;
        assert!((12..36).any(|y| on_edge(19, y) || on_edge(20, y)), "left side found");
        assert!(!on_edge(32, 24) && !on_edge(2, 2), "no edges inside or far outside");
        let distances = distance_transform(64, 48, &edge_map, true).expect("distances");
        assert!(distances.at(32, 24) > 9.0 && distances.at(32, 24) < 14.0, "centre {}", distances.at(32, 24));
        assert!(distances.at(20, 24) <= 1.0);
        let approx = distance_to_edges(&image, &EdgeOptions::default()).expect("distances");
        assert!((approx.at(32, 24) - distances.at(32, 24)).abs() < 0.5, "5×5 mask is close to exact");
    }

    #[test]
    fn colour_and_gray_inputs_agree_and_bad_inputs_are_errors() {
        let gray = square_image();
        let rgb = Image8 { channels: 3, data: gray.data.iter().flat_map(|&v| [v, v, v]).collect(), ..gray.clone() };
        let options = EdgeOptions::default();
        assert_eq!(edges(&gray, &options).expect("gray"), edges(&rgb, &options).expect("rgb"));
        assert!(Image8::gray(0, 10, vec![]).is_err());
        assert!(Image8::gray(4, 4, vec![0; 15]).expect_err("size").to_string().contains("16 bytes"));
        let bad = Image8 { channels: 2, ..gray.clone() };
        assert!(edges(&bad, &options).is_err());
        assert!(edges(&gray, &EdgeOptions { canny_low: f64::NAN, ..options }).is_err());
        let blank = distance_transform(8, 8, &[0; 64], false).expect("no edges");
        assert!(blank.data.iter().all(|&d| d == 255.0), "no edge anywhere: the worst distance everywhere");
        let far =
            distance_transform(400, 1, &(0..400).map(|x| if x == 0 { 255 } else { 0 }).collect::<Vec<u8>>(), true)
                .expect("far");
        assert_eq!(far.at(399, 0), 255.0, "clamped to 255");
    }
}
