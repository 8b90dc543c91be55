//! Checked conversions between the `bodyschema.v1` messages and the library's types. Every
//! failure is an `INVALID_ARGUMENT` (or `NOT_FOUND`) status that names the field.

use bodyschema_calib::vision::Image8;
use bodyschema_model::Camera;
use bodyschema_proto::v1 as pb;
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use tonic::Status;

use crate::robot_args::LoadedRobot;

pub(crate) fn invalid(field: &str, message: impl std::fmt::Display) -> Status {
    Status::invalid_argument(format!("{field}: {message}"))
}

pub(crate) fn finite(field: &str, value: f64) -> Result<f64, Status> {
    if value.is_finite() { Ok(value) } else { Err(invalid(field, format!("{value} is not a finite number"))) }
}

/// Joint positions from home, then the ports, then the named joints (degrees on the wire).
pub(crate) fn positions(
    loaded: &LoadedRobot,
    encoders: Option<&pb::Encoders>,
    field: &str,
) -> Result<Vec<f64>, Status> {
    let robot = &loaded.robot;
    let mut q = robot.home_positions();
    let Some(encoders) = encoders else { return Ok(q) };
    for (k, reading) in encoders.ports.iter().enumerate() {
        loaded
            .profile
            .encoders
            .apply(&reading.port, &reading.values_deg, &mut q)
            .map_err(|e| invalid(&format!("{field}.ports[{k}]"), e))?;
    }
    for (name, value) in &encoders.joints_deg {
        let what = format!("{field}.joints_deg[{name}]");
        let v = robot.variable_index(name).map_err(|e| invalid(&what, e))?;
        q[v] = finite(&what, *value)?.to_radians();
    }
    Ok(q)
}

/// Decodes an image and checks it against the camera's size and the server's pixel limit.
pub(crate) fn image(
    image: Option<&pb::Image>,
    camera: &Camera,
    max_pixels: u64,
    field: &str,
) -> Result<Image8, Status> {
    use pb::image::Encoding;
    let image = image.ok_or_else(|| invalid(field, "no image"))?;
    let (w, h) = (camera.intrinsics.width, camera.intrinsics.height);
    if u64::from(image.width) * u64::from(image.height) > max_pixels {
        return Err(invalid(
            field,
            format!("{}×{} exceeds the server's --max-image-pixels {max_pixels}", image.width, image.height),
        ));
    }
    let decoded = match Encoding::try_from(image.encoding).unwrap_or(Encoding::Unspecified) {
        Encoding::Png => crate::recording::decode_png(std::io::Cursor::new(&image.data), field)
            .map_err(|e| invalid(field, format!("{e:#}")))?,
        Encoding::Jpeg => decode_jpeg(&image.data, max_pixels).map_err(|e| invalid(field, e))?,
        Encoding::Raw8 => {
            let channels = if image.channels == 0 { 1 } else { image.channels };
            let expected = u64::from(image.width) * u64::from(image.height) * u64::from(channels);
            if image.data.len() as u64 != expected {
                return Err(invalid(
                    field,
                    format!(
                        "{} bytes for {}×{}×{channels} raw pixels ({expected} expected)",
                        image.data.len(),
                        image.width,
                        image.height
                    ),
                ));
            }
            Image8 { width: image.width, height: image.height, channels, data: image.data.clone() }
                .checked()
                .map_err(|e| invalid(field, e))?
        }
        Encoding::Unspecified => return Err(invalid(field, "encoding is not set (PNG, JPEG or RAW8)")),
    };
    if u64::from(decoded.width) * u64::from(decoded.height) > max_pixels {
        return Err(invalid(field, format!("the decoded image exceeds the server's --max-image-pixels {max_pixels}")));
    }
    if (decoded.width, decoded.height) != (w, h)
        || (image.width != 0 && (image.width, image.height) != (decoded.width, decoded.height))
    {
        return Err(invalid(
            field,
            format!("the image is {}×{}, camera '{}' is {w}×{h}", decoded.width, decoded.height, camera.name),
        ));
    }
    Ok(decoded)
}

/// Decodes a grey or RGB JPEG, refusing (before allocating) one larger than `max_pixels`:
/// the decoder itself has no limit, and a header can claim 65535 × 65535 pixels.
fn decode_jpeg(data: &[u8], max_pixels: u64) -> Result<Image8, String> {
    let mut decoder = jpeg_decoder::Decoder::new(std::io::Cursor::new(data));
    decoder.set_max_decoding_buffer_size(usize::try_from(max_pixels.saturating_mul(3)).unwrap_or(usize::MAX));
    let pixels = decoder.decode().map_err(|e| format!("not a JPEG: {e}"))?;
    let info = decoder.info().ok_or("a JPEG without a header")?;
    let channels = match info.pixel_format {
        jpeg_decoder::PixelFormat::L8 => 1,
        jpeg_decoder::PixelFormat::RGB24 => 3,
        other => return Err(format!("JPEG pixel format {other:?} is not supported (grey or RGB)")),
    };
    Image8 { width: u32::from(info.width), height: u32::from(info.height), channels, data: pixels }
        .checked()
        .map_err(|e| e.to_string())
}

pub(crate) fn pose(p: &Isometry3<f64>) -> pb::Pose {
    let q = p.rotation.quaternion();
    let t = p.translation.vector;
    pb::Pose { x_m: t.x, y_m: t.y, z_m: t.z, qw: q.w, qx: q.i, qy: q.j, qz: q.k }
}

pub(crate) fn isometry(p: Option<&pb::Pose>, field: &str) -> Result<Isometry3<f64>, Status> {
    let p = p.ok_or_else(|| invalid(field, "no pose"))?;
    let values = [p.x_m, p.y_m, p.z_m, p.qw, p.qx, p.qy, p.qz];
    for (name, v) in ["x_m", "y_m", "z_m", "qw", "qx", "qy", "qz"].iter().zip(values) {
        finite(&format!("{field}.{name}"), v)?;
    }
    let q = Quaternion::new(p.qw, p.qx, p.qy, p.qz);
    if q.norm() < 1e-6 {
        return Err(invalid(field, "the rotation quaternion is zero"));
    }
    Ok(Isometry3::from_parts(Translation3::new(p.x_m, p.y_m, p.z_m), UnitQuaternion::from_quaternion(q)))
}

pub(crate) fn gaze(g: Option<&pb::Gaze>, field: &str) -> Result<[f64; 3], Status> {
    let g = g.ok_or_else(|| invalid(field, "no gaze"))?;
    Ok([
        finite(&format!("{field}.yaw_deg"), g.yaw_deg)?.to_radians(),
        finite(&format!("{field}.pitch_deg"), g.pitch_deg)?.to_radians(),
        finite(&format!("{field}.vergence_deg"), g.vergence_deg)?.to_radians(),
    ])
}

pub(crate) fn gaze_deg(g: &[f64; 3]) -> pb::Gaze {
    pb::Gaze { yaw_deg: g[0].to_degrees(), pitch_deg: g[1].to_degrees(), vergence_deg: g[2].to_degrees() }
}

#[cfg(test)]
mod tests {
    use super::*;
    use opencv::core::{Mat, Scalar, Vector};
    use opencv::prelude::*;

    fn jpeg(width: i32, height: i32) -> Vec<u8> {
        let mat =
            Mat::new_rows_cols_with_default(height, width, opencv::core::CV_8UC1, Scalar::all(90.0)).expect("an image");
        let mut bytes = Vector::<u8>::new();
        opencv::imgcodecs::imencode(".jpg", &mat, &mut bytes, &Vector::new()).expect("JPEG encoding");
        bytes.to_vec()
    }

    #[test]
    fn a_jpeg_decodes_to_the_camera_size_and_one_over_the_pixel_limit_is_refused_before_decoding() {
        let loaded = crate::robot_args::RobotArgs::bundled().load(false).expect("the bundled robot");
        let camera = loaded.profile.camera("left").expect("left camera");
        let message =
            pb::Image { encoding: pb::image::Encoding::Jpeg as i32, data: jpeg(320, 240), ..Default::default() };
        let decoded = image(Some(&message), camera, 1 << 24, "frame.images[0].image").expect("decodes");
        assert_eq!((decoded.width, decoded.height, decoded.channels), (320, 240, 1));
        assert!(decoded.data.iter().all(|&p| p.abs_diff(90) <= 2), "the grey level survives JPEG");
        // The size fields are left out, so only the decoder's own limit can stop it.
        let error = image(Some(&message), camera, 1000, "frame.images[0].image").expect_err("over the limit");
        assert_eq!(error.code(), tonic::Code::InvalidArgument);
        assert!(error.message().starts_with("frame.images[0].image"), "{}", error.message());
        assert!(
            error.message().contains("exceeds maximum allowed size"),
            "the decoder stopped it: {}",
            error.message()
        );
        let wrong = pb::Image { data: jpeg(64, 48), ..message.clone() };
        let error = image(Some(&wrong), camera, 1 << 24, "f").expect_err("wrong size");
        assert!(error.message().contains("camera 'left' is 320×240"), "{}", error.message());
        let broken = pb::Image { data: b"not a jpeg".to_vec(), ..message };
        assert!(image(Some(&broken), camera, 1 << 24, "f").expect_err("broken").message().contains("not a JPEG"));
    }
}
