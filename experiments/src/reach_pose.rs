//! An arm's reach pose as the simulator poses the robot around it: the encoder values of
//! the profile's `[arms.simulation]`, with the arm's joints (which are values of its port)
//! set to where the babbling puts them.

use bodyschema_model::{ArmProfile, ArmSimulation, ModelError, Robot, RobotProfile};

use super::SimError;

/// The reach pose of one arm.
#[derive(Debug, Clone)]
pub struct ReachPose {
    /// The arm, as the profile gives it.
    pub arm: ArmProfile,
    /// Its simulation settings.
    pub simulation: ArmSimulation,
    /// The arm's encoder port.
    pub port: String,
}

impl ReachPose {
    /// The reach pose of the profile's arm `arm` (the first when empty).
    pub fn new(profile: &RobotProfile, arm: &str) -> Result<ReachPose, SimError> {
        let arm = profile.arm(arm)?.clone();
        let simulation = arm.simulation.clone().ok_or_else(|| {
            SimError::Settings(format!(
                "the profile gives no [arms.simulation] for the {} arm (its reach pose, babbling and offsets)",
                arm.name
            ))
        })?;
        let port = arm.port.clone().ok_or_else(|| SimError::Settings(format!("the {} arm has no port", arm.name)))?;
        Ok(ReachPose { arm, simulation, port })
    }

    /// The arm joints' values in the reach pose (degrees, as their port reports them).
    pub fn arm_deg(&self) -> Vec<f64> {
        self.simulation.arm_deg(&self.port)
    }

    /// The encoder values of every port of the pose, the arm's with its joints at `arm_deg`.
    pub fn ports(&self, arm_deg: &[f64]) -> Vec<(String, Vec<f64>)> {
        self.simulation
            .pose_deg
            .iter()
            .map(|(port, values)| {
                let values =
                    if *port == self.port { self.simulation.port_values(port, arm_deg) } else { values.clone() };
                (port.clone(), values)
            })
            .collect()
    }

    /// The robot's joint positions in the pose with the arm's joints at `arm_deg` (degrees).
    pub fn configuration(
        &self,
        robot: &Robot,
        profile: &RobotProfile,
        arm_deg: &[f64],
    ) -> Result<Vec<f64>, ModelError> {
        let mut q = robot.home_positions();
        for (port, values) in self.ports(arm_deg) {
            profile.encoders.apply(&port, &values, &mut q)?;
        }
        Ok(q)
    }
}
