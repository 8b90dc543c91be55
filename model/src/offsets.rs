//! Joint offsets on a named subset of joints: `real = measured + offset`.

use crate::{ModelError, Robot};

/// The joints whose encoder offsets are estimated, resolved once to indices in `q`.
#[derive(Debug, Clone, PartialEq)]
pub struct JointOffsets {
    names: Vec<String>,
    variables: Vec<usize>,
    dof: usize,
}

impl JointOffsets {
    /// Resolves joint names; fails on an unknown, fixed or repeated joint, naming it.
    pub fn new<S: AsRef<str>>(robot: &Robot, names: &[S]) -> Result<JointOffsets, ModelError> {
        let mut variables = Vec::with_capacity(names.len());
        for name in names {
            let v = robot.variable_index(name.as_ref())?;
            if variables.contains(&v) {
                return Err(ModelError::DuplicateJoint { name: name.as_ref().to_owned() });
            }
            variables.push(v);
        }
        Ok(JointOffsets { names: names.iter().map(|n| n.as_ref().to_owned()).collect(), variables, dof: robot.dof() })
    }

    /// The empty set.
    pub fn none(robot: &Robot) -> JointOffsets {
        JointOffsets { names: Vec::new(), variables: Vec::new(), dof: robot.dof() }
    }

    /// The joints' names, in the order of the offsets.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// Index in `q` of each offset.
    pub fn variables(&self) -> &[usize] {
        &self.variables
    }

    /// Number of joints in the set.
    pub fn len(&self) -> usize {
        self.variables.len()
    }

    /// Whether the set has no joints.
    pub fn is_empty(&self) -> bool {
        self.variables.is_empty()
    }

    /// `q[j] += offsets[k]` for the k-th joint of the set, in place. Allocation-free.
    pub fn apply(&self, q: &mut [f64], offsets: &[f64]) -> Result<(), ModelError> {
        if offsets.len() != self.variables.len() {
            return Err(ModelError::Length {
                what: "joint offsets".into(),
                expected: self.variables.len(),
                got: offsets.len(),
            });
        }
        if q.len() != self.dof {
            return Err(ModelError::Length { what: "joint positions".into(), expected: self.dof, got: q.len() });
        }
        for (&v, &offset) in self.variables.iter().zip(offsets) {
            q[v] += offset;
        }
        Ok(())
    }
}
