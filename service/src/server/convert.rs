//! Checked conversions between the `bodyschema.v1` messages and the library's types. Every
//! failure is an `INVALID_ARGUMENT` (or `NOT_FOUND`) status that names the field.

use bodyschema_calib::vision::Image8;
use bodyschema_model::Camera;
use bodyschema_proto::v1 as pb;
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use tonic::Status;

use super::status::{clip, finite, invalid};
use crate::image_decode::{SizeLimits, decode_jpeg, decode_png, decode_raw8};
use crate::loaded_robot::LoadedRobot;

/// Joint positions from home, then the ports, then the named joints (degrees on the wire);
/// every resulting joint value (couplings applied) must be finite and within
/// ±[`bodyschema_model::MAX_JOINT_VALUE`].
pub(crate) fn positions(
    loaded: &LoadedRobot,
    encoders: Option<&pb::Encoders>,
    field: &str,
) -> Result<Vec<f64>, Status> {
    let robot = &loaded.robot;
    let mut q = robot.home_positions();
    let Some(encoders) = encoders else { return Ok(q) };
    for (k, reading) in encoders.ports.iter().enumerate() {
        let what = format!("{field}.ports[{k}]");
        loaded
            .profile
            .encoders
            .apply_measured(robot, &reading.port, &reading.values_deg, &mut q)
            .map_err(|e| invalid(&what, e))?;
    }
    for (name, value) in &encoders.joints_deg {
        let what = format!("{field}.joints_deg[{}]", clip(name));
        let v = robot.variable_index(name).map_err(|e| invalid(&what, e))?;
        q[v] = finite(&what, *value)?.to_radians();
    }
    robot.check_joint_range(&q).map_err(|e| invalid(field, e))?;
    Ok(q)
}

/// Decodes an image and checks it against the camera's size and the server's pixel limit,
/// both before any pixel buffer is made.
pub(crate) fn image(
    image: Option<&pb::Image>,
    camera: &Camera,
    max_pixels: u64,
    field: &str,
) -> Result<Image8, Status> {
    use pb::image::Encoding;
    let image = image.ok_or_else(|| invalid(field, "no image"))?;
    let (w, h) = (camera.intrinsics.width, camera.intrinsics.height);
    let limits = SizeLimits::for_camera(max_pixels, w, h);
    let wrong_size = |e: anyhow::Error| invalid(field, format!("{e:#} ('{}')", camera.name));
    // Sizes given with a PNG or JPEG are checked before decoding, and against the decoded image.
    if image.width != 0 || image.height != 0 {
        limits.check(image.width, image.height).map_err(wrong_size)?;
    }
    let decoded = match Encoding::try_from(image.encoding).unwrap_or(Encoding::Unspecified) {
        Encoding::Png => decode_png(std::io::Cursor::new(&image.data), &limits).map_err(wrong_size)?,
        Encoding::Jpeg => decode_jpeg(&image.data, &limits).map_err(wrong_size)?,
        Encoding::Raw8 => {
            let channels = if image.channels == 0 { 1 } else { image.channels };
            decode_raw8(&image.data, image.width, image.height, channels, &limits).map_err(wrong_size)?
        }
        Encoding::Unspecified => return Err(invalid(field, "encoding is not set (PNG, JPEG or RAW8)")),
    };
    Ok(decoded)
}

/// A pose computed from a client's joints, refused when it is not finite.
pub(crate) fn finite_pose(p: &Isometry3<f64>, field: &str) -> Result<pb::Pose, Status> {
    let message = pose(p);
    let values = [message.x_m, message.y_m, message.z_m, message.qw, message.qx, message.qy, message.qz];
    if values.iter().all(|v| v.is_finite()) {
        Ok(message)
    } else {
        Err(invalid(field, "the joints give a pose that is not finite"))
    }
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
        let what = format!("{field}.{name}");
        if finite(&what, v)?.abs() > 1e4 {
            return Err(invalid(&what, format!("{v} is beyond ±10⁴")));
        }
    }
    let q = Quaternion::new(p.qw, p.qx, p.qy, p.qz);
    if q.norm() < 1e-6 {
        return Err(invalid(field, "the rotation quaternion is zero"));
    }
    Ok(Isometry3::from_parts(Translation3::new(p.x_m, p.y_m, p.z_m), UnitQuaternion::from_quaternion(q)))
}

/// A gaze in radians; each angle must be finite and within ±360°.
pub(crate) fn gaze(g: Option<&pb::Gaze>, field: &str) -> Result<[f64; 3], Status> {
    let g = g.ok_or_else(|| invalid(field, "no gaze"))?;
    let angle = |name: &str, v: f64| -> Result<f64, Status> {
        let what = format!("{field}.{name}");
        let v = finite(&what, v)?;
        if v.abs() > 360.0 {
            return Err(invalid(&what, format!("{v}° is beyond ±360°")));
        }
        Ok(v.to_radians())
    };
    Ok([angle("yaw_deg", g.yaw_deg)?, angle("pitch_deg", g.pitch_deg)?, angle("vergence_deg", g.vergence_deg)?])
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
        assert!(error.message().contains("exceeds the limit"), "the header check stopped it: {}", error.message());
        let wrong = pb::Image { data: jpeg(64, 48), ..message.clone() };
        let error = image(Some(&wrong), camera, 1 << 24, "f").expect_err("wrong size");
        assert!(error.message().contains("the camera is 320×240"), "{}", error.message());
        let broken = pb::Image { data: b"not a jpeg".to_vec(), ..message };
        assert!(image(Some(&broken), camera, 1 << 24, "f").expect_err("broken").message().contains("not a JPEG"));
    }
}
