//! Pinhole cameras with OpenCV intrinsics (x right, y down, z forward; pixel origin at the
//! top-left corner of the top-left pixel, so the centre of pixel (u, v) is (u + 0.5, v + 0.5)).

use nalgebra::{Isometry3, Point2, Point3};

/// OpenCV pinhole intrinsics of an image of `width` × `height` pixels.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Intrinsics {
    /// Image width (pixels).
    pub width: u32,
    /// Image height (pixels).
    pub height: u32,
    /// Focal length along x (pixels).
    pub fx: f64,
    /// Focal length along y (pixels).
    pub fy: f64,
    /// Principal point's x coordinate (pixels).
    pub cx: f64,
    /// Principal point's y coordinate (pixels).
    pub cy: f64,
}

impl Intrinsics {
    /// The bundled robot's eyes: 320 × 240, fx = fy = 257.34, principal point at the centre.
    pub const ICUB_320X240: Intrinsics =
        Intrinsics { width: 320, height: 240, fx: 257.34, fy: 257.34, cx: 160.0, cy: 120.0 };

    /// The same camera at 1/`factor` of its resolution (sizes rounded down): pixel (u, v) of
    /// the coarse image covers pixels `factor`·u … `factor`·u + `factor` − 1 of the fine one
    /// (pixel coordinates start at the top-left corner of the first pixel). 0 counts as 1.
    pub fn downscaled(&self, factor: u32) -> Intrinsics {
        let f = factor.max(1);
        let scale = f as f64;
        Intrinsics {
            width: self.width / f,
            height: self.height / f,
            fx: self.fx / scale,
            fy: self.fy / scale,
            cx: self.cx / scale,
            cy: self.cy / scale,
        }
    }

    /// The pixel where a point in the camera frame projects, or `None` behind the camera.
    pub fn project(&self, p_camera: &Point3<f64>) -> Option<Point2<f64>> {
        (p_camera.z > 0.0).then(|| {
            Point2::new(self.fx * p_camera.x / p_camera.z + self.cx, self.fy * p_camera.y / p_camera.z + self.cy)
        })
    }

    /// Whether a pixel position lies inside the image.
    pub fn contains(&self, pixel: &Point2<f64>) -> bool {
        (0.0..self.width as f64).contains(&pixel.x) && (0.0..self.height as f64).contains(&pixel.y)
    }
}

/// A camera rigidly attached to a link of the robot.
#[derive(Debug, Clone, PartialEq)]
pub struct Camera {
    /// The camera's name in the robot profile.
    pub name: String,
    /// Index of the link the camera is attached to.
    pub link: usize,
    /// The optical frame (OpenCV axes) in that link.
    pub link_from_camera: Isometry3<f64>,
    /// The camera's pinhole intrinsics.
    pub intrinsics: Intrinsics,
}
