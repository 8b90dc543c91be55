//! A calibration frame as the server receives it, from a client or a recorded set, checked
//! and decoded: one image per session camera, in the session's order.

use bodyschema_calib::vision::Image8;
use bodyschema_model::Camera;
use bodyschema_proto::v1 as pb;
use tonic::Status;

use super::convert::{image, positions};
use super::robots::RobotEntry;
use super::status::{clip, invalid};
use crate::image_decode::SizeLimits;

/// A frame as the server receives it: from a client (encoded images on the wire), or from
/// a recorded set on its disk (images decoded already, so not encoded and decoded again).
pub(super) enum FrameIn {
    Wire(pb::StreamRequest),
    Recorded { session_id: String, timestamp_s: f64, encoders: pb::Encoders, images: Vec<(String, Image8)> },
}

/// Checks that every image names a session camera, once, and returns, for each session
/// camera, the index of its image.
fn image_order<'a>(cameras: &[Camera], named: impl Iterator<Item = &'a str>) -> Result<Vec<usize>, Status> {
    let names: Vec<&str> = named.collect();
    for (k, given) in names.iter().enumerate() {
        let field = format!("frame.images[{k}].camera");
        if !cameras.iter().any(|c| c.name == *given) {
            let known: Vec<&str> = cameras.iter().map(|c| c.name.as_str()).collect();
            let why = format!("'{}' is not a camera of this session ({})", clip(given), known.join(", "));
            return Err(invalid(&field, why));
        }
        if names[..k].contains(given) {
            return Err(invalid(&field, format!("'{given}' has an image already")));
        }
    }
    cameras
        .iter()
        .map(|camera| {
            names
                .iter()
                .position(|n| *n == camera.name)
                .ok_or_else(|| invalid("frame.images", format!("no image for camera '{}'", camera.name)))
        })
        .collect()
}

/// A frame's joint positions and images, one per session camera, decoded and checked.
pub(super) fn decode_frame(
    robot: &RobotEntry,
    cameras: &[Camera],
    frame: FrameIn,
    max_pixels: u64,
) -> Result<(Vec<f64>, Vec<Image8>), Status> {
    match frame {
        FrameIn::Wire(request) => {
            let frame = request.frame.unwrap_or_default();
            let q = positions(&robot.loaded, frame.encoders.as_ref(), "frame.encoders")?;
            let order = image_order(cameras, frame.images.iter().map(|i| i.camera.as_str()))?;
            let images = cameras
                .iter()
                .zip(order)
                .map(|(camera, k)| {
                    image(frame.images[k].image.as_ref(), camera, max_pixels, &format!("frame.images[{k}].image"))
                })
                .collect::<Result<_, _>>()?;
            Ok((q, images))
        }
        FrameIn::Recorded { encoders, images, .. } => {
            let q = positions(&robot.loaded, Some(&encoders), "frame.encoders")?;
            let order = image_order(cameras, images.iter().map(|(name, _)| name.as_str()))?;
            // Each image is named once (image_order checks), so each is taken once.
            let mut images: Vec<Option<Image8>> = images.into_iter().map(|(_, image)| Some(image)).collect();
            let mut ordered = Vec::with_capacity(cameras.len());
            for (camera, k) in cameras.iter().zip(order) {
                let image = images[k].take().ok_or_else(|| invalid("frame.images", "an image is named twice"))?;
                let (w, h) = (camera.intrinsics.width, camera.intrinsics.height);
                SizeLimits::for_camera(max_pixels, w, h)
                    .check(image.width, image.height)
                    .map_err(|e| invalid(&format!("frame.images[{k}].image"), format!("{e:#} ('{}')", camera.name)))?;
                ordered.push(image);
            }
            Ok((q, ordered))
        }
    }
}
