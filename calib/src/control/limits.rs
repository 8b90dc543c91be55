//! What the servo law and the reaching IK share: the Jacobian of a subset of a chain's
//! joints, the joint box, and the loop that holds joints a step would push past a limit.

use bodyschema_model::{Chain, ModelError, Robot};
use nalgebra::{DMatrix, Matrix6xX};

/// Some of a robot's joints, moved along one chain: the chain's Jacobian columns gathered
/// onto them, and their position limits.
#[derive(Debug, Clone)]
pub struct JointSubset {
    /// Robot variable index of each joint, in the subset's order.
    variables: Vec<usize>,
    names: Vec<String>,
    /// For each chain column, the subset joint it belongs to.
    column_joint: Vec<Option<usize>>,
    lower: Vec<f64>,
    upper: Vec<f64>,
}

impl JointSubset {
    /// The named joints of `robot` along `chain`; a joint named twice is an error, one off
    /// the chain is an error that names it and `what` the chain moves.
    pub fn new<S: AsRef<str>>(
        robot: &Robot,
        chain: &Chain,
        joints: &[S],
        what: &str,
    ) -> Result<JointSubset, ModelError> {
        let on_chain: Vec<usize> = chain.variables().collect();
        let (mut variables, mut names) = (Vec::new(), Vec::new());
        for name in joints {
            let name = name.as_ref();
            let variable = robot.variable_index(name)?;
            if !on_chain.contains(&variable) {
                return Err(ModelError::JointOffChain { name: name.to_owned(), moved: what.to_owned() });
            }
            if variables.contains(&variable) {
                return Err(ModelError::DuplicateJoint { name: name.to_owned() });
            }
            variables.push(variable);
            names.push(name.to_owned());
        }
        let column_joint = on_chain.iter().map(|v| variables.iter().position(|i| i == v)).collect();
        let limits: Vec<_> = variables.iter().map(|&v| robot.variable_joint(v).limits).collect();
        Ok(JointSubset {
            variables,
            names,
            column_joint,
            lower: limits.iter().map(|l| l.lower).collect(),
            upper: limits.iter().map(|l| l.upper).collect(),
        })
    }

    /// Number of joints in the subset.
    pub fn len(&self) -> usize {
        self.variables.len()
    }

    /// Whether the subset has no joints.
    pub fn is_empty(&self) -> bool {
        self.variables.is_empty()
    }

    /// The robot variable index of each joint, in the subset's order.
    pub fn variables(&self) -> &[usize] {
        &self.variables
    }

    /// The joints' names, in the subset's order.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// The joints' lower position limits (radians or metres), in the subset's order.
    pub fn lower(&self) -> &[f64] {
        &self.lower
    }

    /// The joints' upper position limits (radians or metres), in the subset's order.
    pub fn upper(&self) -> &[f64] {
        &self.upper
    }

    /// The first `rows` rows of a chain Jacobian (6 × chain variables) gathered onto the
    /// subset's joints (`rows` × joints); columns of joints outside the subset are dropped.
    pub fn gather(&self, chain_jacobian: &Matrix6xX<f64>, rows: usize) -> DMatrix<f64> {
        let mut j = DMatrix::zeros(rows, self.variables.len());
        for (column, joint) in self.column_joint.iter().enumerate() {
            if let Some(k) = joint {
                for r in 0..rows {
                    j[(r, *k)] += chain_jacobian[(r, column)];
                }
            }
        }
        j
    }

    /// Each joint of `q` clamped into its limits.
    pub fn clamp(&self, q: &mut [f64]) {
        for (k, &v) in self.variables.iter().enumerate() {
            q[v] = q[v].clamp(self.lower[k], self.upper[k]);
        }
    }

    /// M(q) of the subset's joints and its gradient ([`bodyschema_model::joint_range_cost`]).
    pub fn range_cost(&self, q: &[f64]) -> (f64, Vec<f64>) {
        bodyschema_model::joint_range_cost(&self.variables, &self.lower, &self.upper, q)
    }
}

/// Solves a step with no joint held, then holds each joint that `pushes_out(step, k)` says
/// the step carries past a limit and solves again without it, until a step pushes out no
/// joint that is not held (at most once per joint). `solve(held)` computes the step with the
/// held joints taken out; `None` from it ends the loop with `None`. Returns the last step
/// and the held joints.
///
/// Why: clamping alone lets a joint on its limit take its share of every step and lose it,
/// so the rest of the arm never makes up for it and the motion stalls short of the goal.
pub fn hold_at_limits<T>(
    joints: usize,
    mut solve: impl FnMut(&[bool]) -> Option<T>,
    pushes_out: impl Fn(&T, usize) -> bool,
) -> Option<(T, Vec<bool>)> {
    let mut held = vec![false; joints];
    loop {
        let step = solve(&held)?;
        let mut newly_held = false;
        for (k, h) in held.iter_mut().enumerate() {
            if !*h && pushes_out(&step, k) {
                *h = true;
                newly_held = true;
            }
        }
        if !newly_held {
            return Some((step, held));
        }
    }
}
