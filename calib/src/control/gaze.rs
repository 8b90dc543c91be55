//! Gaze geometry of a stereo head (Jamone et al., RAS 2014): the point the eyes fixate, the
//! gaze configuration q_gaze = [neck yaw, neck pitch, vergence] that fixates a point (eye
//! version and tilt at zero), and the stereo gaze controller q̇_gaze = −G·x that turns the
//! head and eyes onto a target seen in both images.
//!
//! Vergence follows the iCub convention: left pan = version + vergence/2, right pan =
//! version − vergence/2, so positive vergence turns the optical axes towards each other.

use nalgebra::{Isometry3, Matrix3, Point2, Point3, Vector3};
use serde::{Deserialize, Serialize};

use bodyschema_model::{Camera, Chain, Intrinsics, ModelError, Robot, RobotProfile};

/// An error of the gaze geometry: a model error, or a point the eyes cannot fixate.
#[derive(Debug, thiserror::Error)]
pub enum GazeError {
    /// The robot model failed (an unknown joint or link, wrong joint positions).
    #[error(transparent)]
    Model(#[from] ModelError),
    /// The point cannot be fixated: it lies beyond the neck's or the eyes' range, behind
    /// the head, or too close for the eyes to converge on.
    #[error("cannot fixate ({x:.3}, {y:.3}, {z:.3}) m: {why}")]
    Unreachable {
        /// The point's x in the root frame (metres).
        x: f64,
        /// The point's y in the root frame (metres).
        y: f64,
        /// The point's z in the root frame (metres).
        z: f64,
        /// Why the eyes cannot fixate it.
        why: String,
    },
}

/// Where a point projects in one eye: the pixel, the eye's intrinsics, and the point's depth
/// along the optical axis (m).
pub type SeenPixel = (Point2<f64>, Intrinsics, f64);

/// The head's gaze joints and the eyes' chains from the root frame.
#[derive(Debug, Clone)]
pub struct GazeModel {
    left: Chain,
    right: Chain,
    left_camera: Camera,
    right_camera: Camera,
    /// Variable indices: neck yaw, neck pitch, left eye pan, right eye pan.
    neck_yaw: usize,
    neck_pitch: usize,
    left_pan: usize,
    right_pan: usize,
    /// Variable index of the eyes' tilt, where the head has one.
    eyes_tilt: Option<usize>,
    /// Limits of q_gaze = [yaw, pitch, vergence] (radians).
    lower: [f64; 3],
    upper: [f64; 3],
    /// Position limits of neck yaw, neck pitch, left pan, right pan and (if any) tilt.
    joint_limits: Vec<(usize, f64, f64)>,
}

/// Closest points of two lines p + s·d; `None` when they are (nearly) parallel.
fn closest_points(p1: &Point3<f64>, d1: &Vector3<f64>, p2: &Point3<f64>, d2: &Vector3<f64>) -> Option<(f64, f64)> {
    let w = p1 - p2;
    let (a, b, c) = (d1.dot(d1), d1.dot(d2), d2.dot(d2));
    let (d, e) = (d1.dot(&w), d2.dot(&w));
    let denominator = a * c - b * b;
    if denominator < 1e-12 * a * c {
        return None;
    }
    Some(((b * e - c * d) / denominator, (a * e - b * d) / denominator))
}

impl GazeModel {
    /// The gaze the robot profile's `[gaze]` names, in the profile's base frame.
    pub fn from_profile(robot: &Robot, profile: &RobotProfile) -> Result<GazeModel, GazeError> {
        let gaze = profile.gaze()?;
        let (left, right) = (profile.camera(&gaze.left_camera)?, profile.camera(&gaze.right_camera)?);
        let [yaw, pitch, left_pan, right_pan] = &gaze.joints;
        let model = GazeModel::new(robot, &profile.base, left, right, [yaw, pitch, left_pan, right_pan])?;
        match &gaze.eyes_tilt {
            Some(tilt) => model.with_eyes_tilt(robot, tilt),
            None => Ok(model),
        }
    }

    /// The gaze of `robot` seen through its `left` and `right` cameras, moved by the named
    /// neck and eye-pan joints; `root` is the frame points are given in.
    pub fn new(
        robot: &Robot,
        root: &str,
        left: &Camera,
        right: &Camera,
        joints: [&str; 4],
    ) -> Result<GazeModel, GazeError> {
        let [yaw, pitch, lpan, rpan] = joints.map(|j| robot.variable_index(j));
        let (neck_yaw, neck_pitch, left_pan, right_pan) = (yaw?, pitch?, lpan?, rpan?);
        let limits = |v: usize| robot.variable_joint(v).limits;
        let (l, r) = (limits(left_pan), limits(right_pan));
        // Vergence v puts the left pan at +v/2 and the right at −v/2: both must stay in range.
        let vergence_upper = (2.0 * l.upper).min(-2.0 * r.lower);
        let vergence_lower = (2.0 * l.lower).max(-2.0 * r.upper).max(0.0);
        Ok(GazeModel {
            left: Chain::from_camera(robot, left, root)?,
            right: Chain::from_camera(robot, right, root)?,
            left_camera: left.clone(),
            right_camera: right.clone(),
            neck_yaw,
            neck_pitch,
            left_pan,
            right_pan,
            eyes_tilt: None,
            lower: [limits(neck_yaw).lower, limits(neck_pitch).lower, vergence_lower],
            upper: [limits(neck_yaw).upper, limits(neck_pitch).upper, vergence_upper],
            joint_limits: [neck_yaw, neck_pitch, left_pan, right_pan]
                .map(|v| (v, limits(v).lower, limits(v).upper))
                .to_vec(),
        })
    }

    /// The same gaze with the eyes' tilt joint `tilt`, which [`GazeModel::track`] moves.
    pub fn with_eyes_tilt(mut self, robot: &Robot, tilt: &str) -> Result<GazeModel, GazeError> {
        let v = robot.variable_index(tilt)?;
        let limits = robot.variable_joint(v).limits;
        self.eyes_tilt = Some(v);
        self.joint_limits.push((v, limits.lower, limits.upper));
        Ok(self)
    }

    /// The left camera's horizontal focal length (px): a pixel of image error is about
    /// 1/this radians of gaze.
    pub fn focal_px(&self) -> f64 {
        self.left_camera.intrinsics.fx
    }

    /// The limits of q_gaze = [yaw, pitch, vergence] (radians).
    pub fn limits(&self) -> ([f64; 3], [f64; 3]) {
        (self.lower, self.upper)
    }

    /// `q` with the gaze joints set from q_gaze (version and tilt as they are in `q` for the
    /// other head joints; eye version zero).
    pub fn apply(&self, q: &[f64], gaze: &[f64; 3]) -> Vec<f64> {
        let mut q = q.to_vec();
        q[self.neck_yaw] = gaze[0];
        q[self.neck_pitch] = gaze[1];
        q[self.left_pan] = gaze[2] / 2.0;
        q[self.right_pan] = -gaze[2] / 2.0;
        q
    }

    /// q_gaze = [yaw, pitch, vergence] as the joints stand in `q` (the inverse of [`apply`]
    /// when the eyes' version is zero).
    ///
    /// [`apply`]: GazeModel::apply
    pub fn gaze_of(&self, q: &[f64]) -> [f64; 3] {
        [q[self.neck_yaw], q[self.neck_pitch], q[self.left_pan] - q[self.right_pan]]
    }

    /// The root-frame poses of the two cameras at `q`.
    fn cameras(&self, q: &[f64]) -> Result<(Isometry3<f64>, Isometry3<f64>), GazeError> {
        Ok((self.left.forward(q)?.inverse(), self.right.forward(q)?.inverse()))
    }

    /// The fixation point at joint positions `q` (root frame): the midpoint of the closest
    /// points of the two optical axes; `None` when the axes do not meet in front of the eyes.
    pub fn fixation(&self, q: &[f64]) -> Result<Option<Point3<f64>>, GazeError> {
        let (l, r) = self.cameras(q)?;
        let (pl, pr) = (Point3::from(l.translation.vector), Point3::from(r.translation.vector));
        let (dl, dr) = (l.rotation * Vector3::z(), r.rotation * Vector3::z());
        Ok(closest_points(&pl, &dl, &pr, &dr)
            .filter(|(s, t)| *s > 0.0 && *t > 0.0)
            .map(|(s, t)| Point3::from(((pl + dl * s).coords + (pr + dr * t).coords) / 2.0)))
    }

    /// The gaze configuration [yaw, pitch, vergence] that fixates `target` (root frame),
    /// other joints as in `q`: Newton steps on the fixation point within the joint limits,
    /// from aiming the head at the target. Fails, saying why, when the point is out of range.
    pub fn fixate(&self, q: &[f64], target: &Point3<f64>) -> Result<[f64; 3], GazeError> {
        let unreachable = |why: &str| GazeError::Unreachable { x: target.x, y: target.y, z: target.z, why: why.into() };
        let clamp = |g: [f64; 3]| -> [f64; 3] { [0, 1, 2].map(|k| g[k].clamp(self.lower[k], self.upper[k])) };
        let mut gaze = clamp([0.0, 0.0, (self.lower[2] + self.upper[2]) / 4.0]);
        let residual = |gaze: &[f64; 3]| -> Result<Option<Vector3<f64>>, GazeError> {
            Ok(self.fixation(&self.apply(q, gaze))?.map(|p| p - target))
        };
        let Some(mut r) = residual(&gaze)? else { return Err(unreachable("the eyes' axes do not meet")) };
        let h = 1e-6;
        for _ in 0..60 {
            if r.norm() < 1e-6 {
                return Ok(gaze);
            }
            let mut jacobian = Matrix3::zeros();
            for k in 0..3 {
                let mut g = gaze;
                g[k] += h;
                let Some(rk) = residual(&g)? else { return Err(unreachable("the eyes' axes do not meet")) };
                jacobian.set_column(k, &((rk - r) / h));
            }
            let Some(step) = jacobian.lu().solve(&(-r)) else { return Err(unreachable("the gaze is singular there")) };
            // Damped: at most 0.2 rad per joint per step, then back into the limits.
            let scale = (step.amax() / 0.2).max(1.0);
            let next = clamp([0, 1, 2].map(|k| gaze[k] + step[k] / scale));
            let Some(rn) = residual(&next)? else { return Err(unreachable("the eyes' axes do not meet")) };
            if rn.norm() >= r.norm() && next == gaze {
                break;
            }
            (gaze, r) = (next, rn);
        }
        if r.norm() < 1e-4 {
            return Ok(gaze);
        }
        Err(unreachable(&format!(
            "the nearest fixation within the neck's and eyes' limits is {:.0} mm away",
            r.norm() * 1000.0
        )))
    }

    /// x = [(u_L+u_R)/2, (v_L+v_R)/2, u_L−u_R] of `target` (root frame), pixels relative to
    /// each camera's principal point; `None` when a camera does not see it.
    pub fn stereo_error(&self, q: &[f64], target: &Point3<f64>) -> Result<Option<Vector3<f64>>, GazeError> {
        Ok(self.stereo_pixels(q, target)?.map(|[(l, li, _), (r, ri, _)]| {
            let (ul, vl, ur, vr) = (l.x - li.cx, l.y - li.cy, r.x - ri.cx, r.y - ri.cy);
            Vector3::new((ul + ur) / 2.0, (vl + vr) / 2.0, ul - ur)
        }))
    }

    /// The pixels where `point` (root frame) projects in the left and the right image at `q`,
    /// with each camera's intrinsics and the point's depth along its optical axis (m);
    /// `None` when it lies behind either camera.
    pub fn stereo_pixels(&self, q: &[f64], point: &Point3<f64>) -> Result<Option<[SeenPixel; 2]>, GazeError> {
        let (l, r) = self.cameras(q)?;
        let project = |camera: &Camera, root_from_camera: &Isometry3<f64>| {
            let p = root_from_camera.inverse() * point;
            camera.intrinsics.project(&p).map(|px| (px, camera.intrinsics, p.z))
        };
        Ok(match (project(&self.left_camera, &l), project(&self.right_camera, &r)) {
            (Some(left), Some(right)) => Some([left, right]),
            _ => None,
        })
    }

    /// The point (root frame) seen at `left` and `right` pixels at `q`: the midpoint of the
    /// closest points of the two viewing rays; `None` when the rays are parallel or meet
    /// behind the eyes.
    pub fn triangulate(
        &self,
        q: &[f64],
        left: &Point2<f64>,
        right: &Point2<f64>,
    ) -> Result<Option<Point3<f64>>, GazeError> {
        let (l, r) = self.cameras(q)?;
        let ray = |camera: &Camera, root_from_camera: &Isometry3<f64>, px: &Point2<f64>| {
            let i = &camera.intrinsics;
            let direction = Vector3::new((px.x - i.cx) / i.fx, (px.y - i.cy) / i.fy, 1.0);
            (Point3::from(root_from_camera.translation.vector), root_from_camera.rotation * direction)
        };
        let ((pl, dl), (pr, dr)) = (ray(&self.left_camera, &l, left), ray(&self.right_camera, &r, right));
        Ok(closest_points(&pl, &dl, &pr, &dr)
            .filter(|(s, t)| *s > 0.0 && *t > 0.0)
            .map(|(s, t)| Point3::from(((pl + dl * s).coords + (pr + dr * t).coords) / 2.0)))
    }

    /// ∂x/∂q_gaze at `q` for `target`, by central differences.
    pub fn stereo_jacobian(
        &self,
        q: &[f64],
        gaze: &[f64; 3],
        target: &Point3<f64>,
    ) -> Result<Option<Matrix3<f64>>, GazeError> {
        let h = 1e-5;
        let mut jacobian = Matrix3::zeros();
        for k in 0..3 {
            let (mut plus, mut minus) = (*gaze, *gaze);
            plus[k] += h;
            minus[k] -= h;
            let (Some(a), Some(b)) =
                (self.stereo_error(&self.apply(q, &plus), target)?, self.stereo_error(&self.apply(q, &minus), target)?)
            else {
                return Ok(None);
            };
            jacobian.set_column(k, &((a - b) / (2.0 * h)));
        }
        Ok(Some(jacobian))
    }
}

/// The stereo gaze controller q̇_gaze = −G·x with a constant gain G = λ·(∂x/∂q_gaze)⁻¹,
/// the image Jacobian taken once at a reference fixation (the controller of the paper, whose
/// diagonal G is this matrix's dominant part).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GazeController {
    /// G = λ·(∂x/∂q_gaze)⁻¹, mapping the stereo error (pixels) to q̇_gaze (radians per second).
    pub gain: Matrix3<f64>,
}

impl GazeController {
    /// G from the image Jacobian while fixating `reference` (root frame), rate λ (1/s).
    pub fn new(
        model: &GazeModel,
        q: &[f64],
        reference: &Point3<f64>,
        lambda: f64,
    ) -> Result<GazeController, GazeError> {
        let gaze = model.fixate(q, reference)?;
        let jacobian = model.stereo_jacobian(q, &gaze, reference)?.ok_or_else(|| GazeError::Unreachable {
            x: reference.x,
            y: reference.y,
            z: reference.z,
            why: "the reference is not seen by both eyes".into(),
        })?;
        let inverse = jacobian.try_inverse().ok_or_else(|| GazeError::Unreachable {
            x: reference.x,
            y: reference.y,
            z: reference.z,
            why: "the image Jacobian is singular there".into(),
        })?;
        Ok(GazeController { gain: inverse * lambda })
    }

    /// q̇_gaze for the stereo error x.
    pub fn velocity(&self, x: &Vector3<f64>) -> Vector3<f64> {
        -(self.gain * x)
    }
}

/// The gaze controller of the James paper, on pixels alone: each eye pans to centre the target
/// in its image (so vergence follows from u_L − u_R), the eyes' tilt centres it vertically in
/// the left image, and the neck follows the eyes — its yaw turns towards the eyes' version,
/// its pitch towards their tilt — while the neck roll and every other joint are held. At rest
/// the eyes look straight ahead in the head (version and tilt zero), so the neck and the
/// vergence hold the geometric gaze code [`GazeModel::fixate`] gives. Without a tilt joint the
/// neck pitch centres the target vertically itself.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HeadTracker {
    /// Rate of the eyes' tracking (1/s): 10, the eyes settle in about 0.3 s.
    pub eye_rate: f64,
    /// Rate at which the neck takes over the eyes' version and tilt (1/s): 2, five times
    /// slower than the eyes, so the target stays centred while the neck turns.
    pub neck_rate: f64,
    /// Speed limit of every joint it moves (rad/s): 2, about iCub's eye and neck limits.
    pub max_speed: f64,
}

impl Default for HeadTracker {
    fn default() -> Self {
        HeadTracker { eye_rate: 10.0, neck_rate: 2.0, max_speed: 2.0 }
    }
}

impl GazeModel {
    /// How the pixels of a far point on each camera's optical axis move per radian of
    /// variable `v` at `q` (left, right; forward differences). The tracker's signs and gains
    /// come from these, so it needs no target position.
    fn axis_pixel_rates(&self, q: &[f64], v: usize) -> Result<[Vector3<f64>; 2], GazeError> {
        let h = 1e-6;
        let (l, r) = self.cameras(q)?;
        let mut moved = q.to_vec();
        moved[v] += h;
        let (lm, rm) = self.cameras(&moved)?;
        let rate = |camera: &Camera, at: &Isometry3<f64>, now: &Isometry3<f64>| {
            let far = at * Point3::new(0.0, 0.0, 1.0);
            let (before, after) =
                (camera.intrinsics.project(&(at.inverse() * far)), camera.intrinsics.project(&(now.inverse() * far)));
            match (before, after) {
                (Some(b), Some(a)) => Vector3::new((a.x - b.x) / h, (a.y - b.y) / h, 0.0),
                _ => Vector3::zeros(),
            }
        };
        Ok([rate(&self.left_camera, &l, &lm), rate(&self.right_camera, &r, &rm)])
    }

    /// One step of `dt_s` of the [`HeadTracker`] at `q`, the target seen at `left` and `right`
    /// pixels: `q` with the eyes and the neck moved, within their limits and speeds.
    pub fn track(
        &self,
        q: &[f64],
        left: &Point2<f64>,
        right: &Point2<f64>,
        tracker: &HeadTracker,
        dt_s: f64,
    ) -> Result<Vec<f64>, GazeError> {
        let (li, ri) = (&self.left_camera.intrinsics, &self.right_camera.intrinsics);
        let (ul, vl, ur) = (left.x - li.cx, left.y - li.cy, right.x - ri.cx);
        let rates = |v: usize| self.axis_pixel_rates(q, v);
        let ratio = |a: f64, b: f64| if b.abs() > 1e-9 { a / b } else { 0.0 };
        let [lp, _] = rates(self.left_pan)?;
        let [_, rp] = rates(self.right_pan)?;
        let [yaw, _] = rates(self.neck_yaw)?;
        let [pitch, _] = rates(self.neck_pitch)?;
        let mut velocity = vec![0.0; q.len()];
        // Each eye centres the target horizontally in its own image.
        velocity[self.left_pan] = -tracker.eye_rate * ratio(ul, lp.x);
        velocity[self.right_pan] = -tracker.eye_rate * ratio(ur, rp.x);
        // The neck turns as far as the eyes' version, measured in its own radians.
        let version = (q[self.left_pan] + q[self.right_pan]) / 2.0;
        velocity[self.neck_yaw] = tracker.neck_rate * version * ratio(lp.x, yaw.x);
        match self.eyes_tilt {
            Some(tilt) => {
                let [t, _] = rates(tilt)?;
                velocity[tilt] = -tracker.eye_rate * ratio(vl, t.y);
                velocity[self.neck_pitch] = tracker.neck_rate * q[tilt] * ratio(t.y, pitch.y);
            }
            None => velocity[self.neck_pitch] = -tracker.eye_rate * ratio(vl, pitch.y),
        }
        let mut next = q.to_vec();
        for &(v, lower, upper) in &self.joint_limits {
            let step = velocity[v].clamp(-tracker.max_speed, tracker.max_speed) * dt_s;
            next[v] = (q[v] + step).clamp(lower, upper);
        }
        Ok(next)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model() -> (Robot, GazeModel) {
        let (robot, _, gaze) = crate::bundled_gaze_for_tests();
        (robot, gaze)
    }

    #[test]
    fn fixating_a_point_and_the_fixation_point_are_inverse() {
        let (robot, gaze) = model();
        let q = robot.home_positions();
        // Points in front of the robot (x forward in the root frame is negative for iCub).
        for target in [Point3::new(-0.35, 0.05, 0.35), Point3::new(-0.3, 0.15, 0.2), Point3::new(-0.5, -0.1, 0.45)] {
            let g = gaze.fixate(&q, &target).unwrap_or_else(|e| panic!("{e}"));
            let (lo, hi) = gaze.limits();
            assert!((0..3).all(|k| g[k] >= lo[k] && g[k] <= hi[k]), "{g:?} within the limits");
            let p = gaze.fixation(&gaze.apply(&q, &g)).expect("fk").expect("the axes meet");
            assert!((p - target).norm() < 1e-4, "fixation {p} vs target {target}");
            assert!(g[2] > 0.0, "the eyes converge");
        }
    }

    /// Runs the head tracker on the target's projections for `seconds` from `q`.
    fn tracked(gaze: &GazeModel, mut q: Vec<f64>, target: &Point3<f64>, seconds: f64) -> Vec<f64> {
        let tracker = HeadTracker::default();
        for _ in 0..(seconds / 0.01) as usize {
            let [(l, _, _), (r, _, _)] = gaze.stereo_pixels(&q, target).expect("fk").expect("seen");
            q = gaze.track(&q, &l, &r, &tracker, 0.01).expect("step");
        }
        q
    }

    #[test]
    fn the_head_tracker_on_pixels_ends_at_the_geometric_gaze_code() {
        let (robot, plain) = model();
        let with_tilt = plain.clone().with_eyes_tilt(&robot, "eyes_tilt").expect("tilt");
        let tilt = robot.variable_index("eyes_tilt").expect("tilt");
        let home = robot.home_positions();
        for target in [Point3::new(-0.35, 0.05, 0.35), Point3::new(-0.3, 0.15, 0.2), Point3::new(-0.4, -0.1, 0.3)] {
            let geometric = plain.fixate(&home, &target).expect("fixate");
            for gaze in [&plain, &with_tilt] {
                let q = tracked(gaze, home.clone(), &target, 6.0);
                let code = gaze.gaze_of(&q);
                for k in 0..3 {
                    assert!(
                        (code[k] - geometric[k]).abs().to_degrees() < 0.1,
                        "{target}: tracked {code:?}, geometric {geometric:?}"
                    );
                }
                let version = (q[gaze.left_pan] + q[gaze.right_pan]) / 2.0;
                assert!(
                    version.abs().to_degrees() < 0.1 && q[tilt].abs().to_degrees() < 0.1,
                    "eyes centred in the head"
                );
            }
        }
    }

    #[test]
    fn points_out_of_range_are_reported_not_fixated() {
        let (robot, gaze) = model();
        let q = robot.home_positions();
        for target in [Point3::new(2.0, 0.0, 0.3), Point3::new(-0.3, 0.0, 3.0)] {
            let error = gaze.fixate(&q, &target).expect_err("behind or above the head");
            assert!(matches!(error, GazeError::Unreachable { .. }), "{error}");
            assert!(error.to_string().contains("cannot fixate"), "{error}");
        }
    }

    #[test]
    fn the_stereo_gaze_controller_converges_on_visible_targets() {
        let (robot, gaze) = model();
        let q = robot.home_positions();
        let controller = GazeController::new(&gaze, &q, &Point3::new(-0.35, 0.0, 0.35), 2.0).expect("controller");
        for target in [Point3::new(-0.4, 0.08, 0.3), Point3::new(-0.3, -0.06, 0.42)] {
            // Start looking elsewhere, with the target in view of both eyes.
            let mut g = gaze.fixate(&q, &Point3::new(-0.37, 0.03, 0.34)).expect("start");
            let dt = 0.02;
            let mut x = gaze.stereo_error(&gaze.apply(&q, &g), &target).expect("fk").expect("the target is in view");
            for _ in 0..400 {
                let v = controller.velocity(&x);
                g = [g[0] + v[0] * dt, g[1] + v[1] * dt, g[2] + v[2] * dt];
                x = gaze.stereo_error(&gaze.apply(&q, &g), &target).expect("fk").expect("still in view");
            }
            assert!(x.norm() < 0.05, "x = {x} px after 8 s");
            let p = gaze.fixation(&gaze.apply(&q, &g)).expect("fk").expect("the axes meet");
            assert!((p - target).norm() < 2e-3, "fixating {p} instead of {target}");
        }
    }
}
