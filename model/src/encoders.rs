//! Encoder mapping: a robot reports joint values per port (degrees on the wire, in the
//! robot's own order, some of them driving several coupled URDF joints); this turns a port's
//! values into entries of `q` (radians) and back.

use std::collections::{BTreeMap, HashMap};

use nalgebra::DMatrix;
use serde::Deserialize;

use crate::error::ensure_finite;
use crate::{JointKind, ModelError, Robot};

/// One encoder port: the names of the values it reports, in order. A name equal to a URDF
/// joint drives that joint one to one; other names feed couplings; `_` ignores a slot.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PortSpec {
    /// The port's name.
    pub name: String,
    /// The names of the port's values, in wire order.
    pub values: Vec<String>,
}

/// A joint driven by a linear combination of port values: `joint = Σ gain · value`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CouplingSpec {
    /// The URDF joint the coupling drives.
    pub joint: String,
    /// The gain of each port value in the sum, by value name.
    pub terms: BTreeMap<String, f64>,
}

/// The value name that ignores a slot of a port.
pub const IGNORED_VALUE: &str = "_";

/// The robot profile's encoder ports, resolved against the robot: port values to `q` and back.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct EncoderMap {
    ports: Vec<Port>,
}

#[derive(Debug, Clone, PartialEq)]
struct Port {
    name: String,
    values: Vec<String>,
    writes: Vec<JointWrite>,
}

/// `q[variable] = unit · Σ gain · value[index]`, with `unit` converting degrees to radians
/// (or millimetres to metres for a prismatic joint).
#[derive(Debug, Clone, PartialEq)]
struct JointWrite {
    variable: usize,
    unit: f64,
    terms: Vec<(usize, f64)>,
}

impl EncoderMap {
    /// Resolves ports and couplings against the robot; every name must mean something.
    pub fn new(robot: &Robot, ports: &[PortSpec], couplings: &[CouplingSpec]) -> Result<EncoderMap, ModelError> {
        let bad = |message: String| ModelError::Structure { path: robot.source().to_owned(), message };
        // Where each value name lives: (port, slot).
        let mut value_slot: HashMap<&str, (usize, usize)> = HashMap::new();
        for (p, port) in ports.iter().enumerate() {
            if ports[..p].iter().any(|other| other.name == port.name) {
                return Err(bad(format!("encoder port '{}' is defined twice", port.name)));
            }
            for (slot, value) in port.values.iter().enumerate() {
                if value != IGNORED_VALUE && value_slot.insert(value, (p, slot)).is_some() {
                    return Err(bad(format!("encoder value '{value}' appears twice")));
                }
            }
        }
        let unit_of = |variable: usize| match robot.variable_joint(variable).kind {
            JointKind::Prismatic => 1e-3,
            _ => std::f64::consts::PI / 180.0,
        };

        let mut writes: Vec<Vec<JointWrite>> = vec![Vec::new(); ports.len()];
        let mut driven: BTreeMap<usize, String> = BTreeMap::new();
        let mut used: Vec<&str> = Vec::new();
        for coupling in couplings {
            let variable = robot.variable_index(&coupling.joint)?;
            if driven.insert(variable, format!("coupling of '{}'", coupling.joint)).is_some() {
                return Err(bad(format!("joint '{}' has two couplings", coupling.joint)));
            }
            let mut port_of_terms = None;
            let mut terms = Vec::new();
            for (value, &gain) in &coupling.terms {
                ensure_finite(|| format!("gain of '{value}' in the coupling of '{}'", coupling.joint), gain)?;
                let &(p, slot) = value_slot.get(value.as_str()).ok_or_else(|| {
                    bad(format!("coupling of '{}' uses '{value}', which no port reports", coupling.joint))
                })?;
                if *port_of_terms.get_or_insert(p) != p {
                    return Err(bad(format!("coupling of '{}' mixes values of two ports", coupling.joint)));
                }
                terms.push((slot, gain));
                used.push(value);
            }
            let Some(p) = port_of_terms else {
                return Err(bad(format!("coupling of '{}' has no terms", coupling.joint)));
            };
            writes[p].push(JointWrite { variable, unit: unit_of(variable), terms });
        }
        for (p, port) in ports.iter().enumerate() {
            for (slot, value) in port.values.iter().enumerate() {
                if value == IGNORED_VALUE || used.contains(&value.as_str()) {
                    continue;
                }
                let variable = robot.variable_index(value).map_err(|_| {
                    bad(format!(
                        "port '{}' value '{value}' is neither a moving joint of the robot nor used by a coupling",
                        port.name
                    ))
                })?;
                if let Some(other) = driven.insert(variable, format!("port '{}'", port.name)) {
                    return Err(bad(format!(
                        "joint '{value}' is driven both by port '{}' and by the {other}",
                        port.name
                    )));
                }
                writes[p].push(JointWrite { variable, unit: unit_of(variable), terms: vec![(slot, 1.0)] });
            }
        }
        let ports = ports
            .iter()
            .zip(writes)
            .map(|(spec, writes)| Port { name: spec.name.clone(), values: spec.values.clone(), writes })
            .collect();
        Ok(EncoderMap { ports })
    }

    /// The names of the ports, in the profile's order.
    pub fn port_names(&self) -> impl Iterator<Item = &str> {
        self.ports.iter().map(|p| p.name.as_str())
    }

    /// The names of a port's values, in wire order.
    pub fn port_values(&self, port: &str) -> Result<&[String], ModelError> {
        Ok(&self.port(port)?.values)
    }

    fn port(&self, name: &str) -> Result<&Port, ModelError> {
        self.ports.iter().find(|p| p.name == name).ok_or_else(|| ModelError::UnknownPort {
            name: name.to_owned(),
            known: self.port_names().collect::<Vec<_>>().join(", "),
        })
    }

    /// [`EncoderMap::apply`], then every joint of `q` checked to be finite and within
    /// ±[`crate::MAX_JOINT_VALUE`]: how measured encoders become joint positions, for recorded
    /// sets and gRPC clients alike.
    pub fn apply_measured(
        &self,
        robot: &Robot,
        port: &str,
        values_deg: &[f64],
        q: &mut [f64],
    ) -> Result<(), ModelError> {
        self.apply(port, values_deg, q)?;
        robot.check_joint_range(q)
    }

    /// Writes the joints a port drives into `q` from the port's values in degrees.
    /// Joints the port does not drive keep their value. Allocation-free.
    pub fn apply(&self, port: &str, values_deg: &[f64], q: &mut [f64]) -> Result<(), ModelError> {
        let port = self.port(port)?;
        if values_deg.len() != port.values.len() {
            return Err(ModelError::Length {
                what: format!("encoder port '{}'", port.name),
                expected: port.values.len(),
                got: values_deg.len(),
            });
        }
        for (slot, &v) in values_deg.iter().enumerate() {
            ensure_finite(|| format!("encoder port '{}' value {slot} ('{}')", port.name, port.values[slot]), v)?;
        }
        if let Some(w) = port.writes.iter().find(|w| w.variable >= q.len()) {
            return Err(ModelError::Length { what: "joint positions".into(), expected: w.variable + 1, got: q.len() });
        }
        // Finite values can still couple into an infinite joint (1.7e308 + 1.7e308): checked
        // before anything is written, so a refused reading leaves `q` as it was.
        let mut written = Vec::with_capacity(port.writes.len());
        for (k, w) in port.writes.iter().enumerate() {
            let value = w.unit * w.terms.iter().map(|&(slot, gain)| gain * values_deg[slot]).sum::<f64>();
            ensure_finite(
                || format!("encoder port '{}': coupled joint {k} (variable {})", port.name, w.variable),
                value,
            )?;
            written.push(value);
        }
        for (w, value) in port.writes.iter().zip(written) {
            q[w.variable] = value;
        }
        Ok(())
    }

    /// The port values (degrees) that produce the joints in `q`: the least-squares inverse
    /// of [`EncoderMap::apply`], exact when the joints are consistent with the coupling.
    /// Used by simulators that must write encoder readings for a known configuration.
    pub fn encode(&self, port: &str, q: &[f64]) -> Result<Vec<f64>, ModelError> {
        let port = self.port(port)?;
        let mut coupling = DMatrix::zeros(port.writes.len(), port.values.len());
        let mut joints = DMatrix::zeros(port.writes.len(), 1);
        for (row, w) in port.writes.iter().enumerate() {
            let value = *q.get(w.variable).ok_or_else(|| ModelError::Length {
                what: "joint positions".into(),
                expected: w.variable + 1,
                got: q.len(),
            })?;
            joints[row] = value / w.unit;
            for &(slot, gain) in &w.terms {
                coupling[(row, slot)] = gain;
            }
        }
        let values = coupling
            .pseudo_inverse(1e-12)
            .map_err(|e| ModelError::Structure { path: port.name.clone().into(), message: e.to_owned() })?
            * joints;
        Ok(values.iter().copied().collect())
    }
}
