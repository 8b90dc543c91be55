//! `servo-sim --rerun`: the traced closed-loop reach (entity paths under the view's root,
//! camera frame, metres), one `frame` per control step and `time` its time:
//!
//! | path | what |
//! |---|---|
//! | `servo/hand/real`, `servo/hand/believed`, `servo/goal` | the real hand, the hand on the calibrated kinematics, the grasp position |
//! | `servo/hand/real_path` | the real hand's path so far |
//! | `servo/error/translation_m`, `…/rotation_rad`, `…/true_translation_m` | the servo error on the believed kinematics and the real hand's distance from the grasp |
//! | `servo/velocity/<joint>` | the commanded joint velocities (rad/s) |
//! | `servo/result` | the table of every pose's fingertip errors, open and closed loop |

use bodyschema_experiments::servo_experiment::TraceSample;

use super::LiveView;
use crate::overlay::{AFTER, BEFORE};

/// Logs the traced reach of pose `pose` and the run's table (`table`, as printed).
pub fn log_servo(view: &LiveView, pose: usize, trace: &[TraceSample], joints: &[String], table: &str) {
    let point = |p: [f64; 3]| [p[0] as f32, p[1] as f32, p[2] as f32];
    let mut path = Vec::with_capacity(trace.len());
    for (k, s) in trace.iter().enumerate() {
        view.at_frame(k as u64, s.time_s);
        path.push(point(s.real_hand_m));
        view.log(
            "servo/hand/real",
            &rerun::Points3D::new([point(s.real_hand_m)])
                .with_colors([BEFORE])
                .with_radii([rerun::Radius::new_ui_points(6.0)]),
        );
        view.log(
            "servo/hand/believed",
            &rerun::Points3D::new([point(s.believed_hand_m)])
                .with_colors([AFTER])
                .with_radii([rerun::Radius::new_ui_points(6.0)]),
        );
        view.log(
            "servo/goal",
            &rerun::Points3D::new([point(s.goal_m)])
                .with_colors([[255, 255, 255]])
                .with_radii([rerun::Radius::new_ui_points(8.0)]),
        );
        view.log("servo/hand/real_path", &rerun::LineStrips3D::new([path.clone()]).with_colors([BEFORE]));
        let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
        view.log("servo/error/translation_m", &rerun::Scalars::single(norm(&s.error[..3])));
        view.log("servo/error/rotation_rad", &rerun::Scalars::single(norm(&s.error[3..])));
        view.log("servo/error/true_translation_m", &rerun::Scalars::single(s.true_translation_m));
        for (joint, v) in joints.iter().zip(&s.velocities) {
            view.log(&format!("servo/velocity/{joint}"), &rerun::Scalars::single(*v));
        }
    }
    view.log_static("servo/result", &rerun::TextDocument::new(format!("traced pose {pose}\n\n{table}")));
    view.flush();
}
