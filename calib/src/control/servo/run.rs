//! Runs of the controller on the model itself: steps until the goal is reached, the error
//! stalls or the step budget runs out.

use nalgebra::Isometry3;
use serde::{Deserialize, Serialize};

use super::{ServoConfig, ServoError, ServoModel, pose_error, servo_step};

/// How a run of the controller ended.
#[derive(Debug, Clone, PartialEq)]
pub enum RunStatus {
    /// The goal was reached.
    Converged,
    /// The error stopped shrinking before the goal: the goal is out of reach (or blocked by
    /// joint limits); `closest` is the nearest hand pose reached and `error` its e.
    Unreachable {
        /// The nearest hand pose reached, in the eye frame.
        closest: Isometry3<f64>,
        /// e = [t (m), θu (rad)] at that pose.
        error: [f64; 6],
    },
    /// Still improving when the step budget ran out.
    StepLimit {
        /// e = [t (m), θu (rad)] when the budget ran out.
        error: [f64; 6],
    },
}

/// Watches the error norm of successive steps and calls a goal unreachable when it has not
/// improved by `min_improvement` (relative) over `patience` steps.
#[derive(Debug, Clone)]
pub struct Progress {
    patience: usize,
    min_improvement: f64,
    best: f64,
    since_best: usize,
}

impl Progress {
    /// A watch that stalls after `patience` steps (at least 1) without `min_improvement` (relative).
    pub fn new(patience: usize, min_improvement: f64) -> Progress {
        Progress { patience: patience.max(1), min_improvement, best: f64::INFINITY, since_best: 0 }
    }

    /// Feeds one step's error; true when the run has stalled.
    pub fn stalled(&mut self, error: &[f64; 6]) -> bool {
        // Metres and radians weighed so that 1 cm counts like about 6°.
        let norm = (error[..3].iter().map(|v| v * v).sum::<f64>()
            + 0.01 * error[3..].iter().map(|v| v * v).sum::<f64>())
        .sqrt();
        if norm < self.best * (1.0 - self.min_improvement) {
            self.best = norm;
            self.since_best = 0;
        } else {
            self.since_best += 1;
        }
        self.since_best >= self.patience
    }
}

/// One sample of a run, for plots.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunSample {
    /// Time since the start of the run (seconds).
    pub time_s: f64,
    /// e = [t (m), θu (rad)] before the step.
    pub error: [f64; 6],
    /// The commanded joint velocities (rad/s), in [`ServoModel::joint_names`] order.
    pub velocities: Vec<f64>,
}

/// A run of the controller on the model itself (the robot moves exactly as commanded and
/// the model is the truth): what open-loop motion with a kinematic model does, and the
/// test bench of the law.
#[derive(Debug, Clone, PartialEq)]
pub struct Run {
    /// The joint positions at the end (the closest ones when unreachable), every robot variable.
    pub q: Vec<f64>,
    /// How the run ended.
    pub status: RunStatus,
    /// Number of control steps run.
    pub steps: usize,
    /// One sample per step.
    pub samples: Vec<RunSample>,
}

/// Runs [`servo_step`] from `q` until the goal is reached, the error stalls (`patience`
/// steps without 0.1 % improvement) or `max_steps`; the last two end as unreachable.
pub fn run_on_model(
    model: &ServoModel,
    q: &[f64],
    camera_from_desired: &Isometry3<f64>,
    config: &ServoConfig,
    max_steps: usize,
    patience: usize,
) -> Result<Run, ServoError> {
    let mut q = q.to_vec();
    let mut progress = Progress::new(patience, 1e-3);
    let mut samples = Vec::new();
    let (mut closest_q, mut closest_norm) = (q.clone(), f64::INFINITY);
    let mut stalled = false;
    for step in 0..max_steps {
        let command = servo_step(model, &q, camera_from_desired, config)?;
        samples.push(RunSample {
            time_s: step as f64 * config.period_s,
            error: command.error,
            velocities: command.velocities.clone(),
        });
        if command.converged {
            return Ok(Run { q, status: RunStatus::Converged, steps: step, samples });
        }
        let norm = command.error.iter().map(|v| v * v).sum::<f64>();
        if norm < closest_norm {
            (closest_q, closest_norm) = (q.clone(), norm);
        }
        if progress.stalled(&command.error) {
            stalled = true;
            break;
        }
        for (k, &v) in model.joint_variables().iter().enumerate() {
            q[v] += command.velocities[k] * config.period_s;
        }
    }
    let steps = samples.len();
    if !stalled {
        let e = pose_error(camera_from_desired, &model.camera_from_hand(&q)?);
        return Ok(Run {
            q,
            status: RunStatus::StepLimit { error: [e[0], e[1], e[2], e[3], e[4], e[5]] },
            steps,
            samples,
        });
    }
    let closest = model.camera_from_hand(&closest_q)?;
    let e = pose_error(camera_from_desired, &closest);
    Ok(Run {
        q: closest_q,
        status: RunStatus::Unreachable { closest, error: [e[0], e[1], e[2], e[3], e[4], e[5]] },
        steps,
        samples,
    })
}
