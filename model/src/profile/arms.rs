//! The arms of a robot profile: for each, the joints calibrated and servoed, the hand and
//! fingertip links, the links rendered for scoring, and how the simulator poses it.

use std::collections::BTreeMap;

use serde::Deserialize;

use crate::{EncoderMap, ModelError, Robot};

/// One arm as the profile file writes it (`[[arms]]`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmSpec {
    /// The arm's name ("right", "left"), as `--arm` and the gRPC `arm` fields name it.
    pub name: String,
    /// The joints calibrated and servoed, from the shoulder to the wrist.
    pub joints: Vec<String>,
    /// The link that servoing, HandPose and `evaluate` report.
    pub hand: String,
    /// The fingertip links projected in overlays, `evaluate` and `servo-sim` (the first two:
    /// the fingers on either side of a grasped object).
    #[serde(default)]
    pub fingertips: Vec<String>,
    /// The links at or below these are rendered and scored.
    pub render_from: Vec<String>,
    /// The encoder port that reports this arm (the simulator records it).
    pub port: Option<String>,
    /// The posture between reaching attempts (degrees, one per joint); the joints' range
    /// centres when omitted.
    pub rest_deg: Option<Vec<f64>>,
    /// How the simulator poses the arm.
    pub simulation: Option<SimulationSpec>,
}

/// Where the simulator babbles an arm (`[arms.simulation]`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimulationSpec {
    /// The reach pose: encoder values per port (degrees), with the hand in view of the cameras.
    pub pose_deg: BTreeMap<String, Vec<f64>>,
    /// The babbling's amplitude per arm joint (degrees).
    pub babble_deg: Vec<f64>,
    /// Added to the arm's joints when the arm swings out of view (degrees; none: it stays).
    pub away_deg: Option<Vec<f64>>,
    /// The true offsets of a simulated set when none are given (degrees, per arm joint).
    pub offsets_deg: Option<Vec<f64>>,
}

/// An arm checked against its robot.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmProfile {
    /// The arm's name.
    pub name: String,
    /// The joints calibrated and servoed.
    pub joints: Vec<String>,
    /// The hand link.
    pub hand: String,
    /// The fingertip links.
    pub fingertips: Vec<String>,
    /// The links at or below these are rendered and scored.
    pub render_from: Vec<String>,
    /// The arm's encoder port, if the profile names one.
    pub port: Option<String>,
    /// The rest posture (radians, one per joint).
    pub rest: Vec<f64>,
    /// How the simulator poses the arm, if the profile says.
    pub simulation: Option<ArmSimulation>,
}

/// The simulator's pose of an arm, checked.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmSimulation {
    /// The reach pose: encoder values per port (degrees).
    pub pose_deg: BTreeMap<String, Vec<f64>>,
    /// Where each arm joint is among its port's values (the simulator babbles those values).
    pub port_slots: Vec<usize>,
    /// The babbling's amplitude per arm joint (degrees).
    pub babble_deg: Vec<f64>,
    /// The swing out of view per arm joint (degrees), if any.
    pub away_deg: Option<Vec<f64>>,
    /// The default true offsets per arm joint (degrees).
    pub offsets_deg: Vec<f64>,
}

/// The default true offsets of a simulated 7-joint arm (degrees, shoulder to wrist): the
/// calibration benchmark's reference offsets, up to 20° on the wrist.
pub const REFERENCE_OFFSETS_DEG: [f64; 7] = [-10.0, -10.0, 6.0, -7.0, -1.0, -20.0, 7.0];

/// "KEY: message" for an error found under `key` of the profile.
pub(crate) fn at(key: &str) -> impl Fn(ModelError) -> ModelError + '_ {
    move |e| ModelError::Invalid { key: key.to_owned(), message: e.to_string() }
}

fn invalid(key: &str, message: impl Into<String>) -> ModelError {
    ModelError::Invalid { key: key.to_owned(), message: message.into() }
}

fn finite_list(key: &str, values: &[f64], expected: usize) -> Result<(), ModelError> {
    if values.len() != expected {
        return Err(invalid(key, format!("expected {expected} values, got {}", values.len())));
    }
    if let Some(v) = values.iter().find(|v| !v.is_finite()) {
        return Err(invalid(key, format!("{v} is not a finite number")));
    }
    Ok(())
}

impl ArmProfile {
    /// Checks arm `index` of the profile against `robot` and its encoder ports.
    pub(crate) fn from_spec(
        spec: &ArmSpec,
        index: usize,
        robot: &Robot,
        encoders: &EncoderMap,
    ) -> Result<ArmProfile, ModelError> {
        let key = |field: &str| format!("arms[{index}].{field}");
        if spec.joints.is_empty() {
            return Err(invalid(&key("joints"), "an arm needs at least one joint"));
        }
        for (k, joint) in spec.joints.iter().enumerate() {
            robot.variable_index(joint).map_err(at(&format!("arms[{index}].joints[{k}]")))?;
        }
        robot.link_index(&spec.hand).map_err(at(&key("hand")))?;
        for (k, tip) in spec.fingertips.iter().enumerate() {
            robot.link_index(tip).map_err(at(&format!("arms[{index}].fingertips[{k}]")))?;
        }
        if spec.render_from.is_empty() {
            return Err(invalid(&key("render_from"), "name at least one link to render"));
        }
        for (k, link) in spec.render_from.iter().enumerate() {
            robot.link_index(link).map_err(at(&format!("arms[{index}].render_from[{k}]")))?;
        }
        if let Some(port) = &spec.port {
            encoders.port_values(port).map_err(at(&key("port")))?;
        }
        let rest = match &spec.rest_deg {
            Some(rest) => {
                finite_list(&key("rest_deg"), rest, spec.joints.len())?;
                rest.iter().map(|d| d.to_radians()).collect()
            }
            None => spec
                .joints
                .iter()
                .map(|j| robot.variable_index(j).map(|v| robot.variable_joint(v).limits))
                .map(|l| {
                    l.map(|l| if l.lower.is_finite() && l.upper.is_finite() { 0.5 * (l.lower + l.upper) } else { 0.0 })
                })
                .collect::<Result<_, _>>()?,
        };
        let simulation = match &spec.simulation {
            Some(s) => Some(ArmSimulation::from_spec(s, &key("simulation"), spec, encoders)?),
            None => None,
        };
        Ok(ArmProfile {
            name: spec.name.clone(),
            joints: spec.joints.clone(),
            hand: spec.hand.clone(),
            fingertips: spec.fingertips.clone(),
            render_from: spec.render_from.clone(),
            port: spec.port.clone(),
            rest,
            simulation,
        })
    }
}

impl ArmSimulation {
    fn from_spec(
        spec: &SimulationSpec,
        key: &str,
        arm: &ArmSpec,
        encoders: &EncoderMap,
    ) -> Result<ArmSimulation, ModelError> {
        let n = arm.joints.len();
        for (port, values) in &spec.pose_deg {
            let names = encoders.port_values(port).map_err(at(&format!("{key}.pose_deg.{port}")))?;
            finite_list(&format!("{key}.pose_deg.{port}"), values, names.len())?;
        }
        let port =
            arm.port.as_deref().ok_or_else(|| invalid(key, "the arm's `port` must be named for the simulator"))?;
        if !spec.pose_deg.contains_key(port) {
            return Err(invalid(&format!("{key}.pose_deg"), format!("the pose must give the arm's port '{port}'")));
        }
        let names = encoders.port_values(port)?;
        let port_slots = arm
            .joints
            .iter()
            .map(|joint| {
                names.iter().position(|v| v == joint).ok_or_else(|| {
                    invalid(key, format!("joint '{joint}' is not a value of port '{port}', so it cannot be babbled"))
                })
            })
            .collect::<Result<_, _>>()?;
        finite_list(&format!("{key}.babble_deg"), &spec.babble_deg, n)?;
        if let Some(away) = &spec.away_deg {
            finite_list(&format!("{key}.away_deg"), away, n)?;
        }
        let offsets_deg = match &spec.offsets_deg {
            Some(offsets) => {
                finite_list(&format!("{key}.offsets_deg"), offsets, n)?;
                offsets.clone()
            }
            None => (0..n).map(|k| REFERENCE_OFFSETS_DEG.get(k).copied().unwrap_or(0.0)).collect(),
        };
        Ok(ArmSimulation {
            pose_deg: spec.pose_deg.clone(),
            port_slots,
            babble_deg: spec.babble_deg.clone(),
            away_deg: spec.away_deg.clone(),
            offsets_deg,
        })
    }

    /// The arm joints' values in the reach pose (degrees, port values).
    pub fn arm_deg(&self, port: &str) -> Vec<f64> {
        let values = self.pose_deg.get(port).map(Vec::as_slice).unwrap_or(&[]);
        self.port_slots.iter().map(|&k| values.get(k).copied().unwrap_or(0.0)).collect()
    }

    /// The arm's port values with the arm joints set to `arm_deg` and the rest as in the pose.
    pub fn port_values(&self, port: &str, arm_deg: &[f64]) -> Vec<f64> {
        let mut values = self.pose_deg.get(port).cloned().unwrap_or_default();
        for (&slot, value) in self.port_slots.iter().zip(arm_deg) {
            if let Some(v) = values.get_mut(slot) {
                *v = *value;
            }
        }
        values
    }
}
