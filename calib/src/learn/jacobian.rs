//! The learned image Jacobian of the James paper: at a fixated arm configuration the head is
//! held, m small arm perturbations Δq give the hand's image motion Δu = [Δu_R, Δu_L, Δv_L],
//! J (3 × n, pixels per radian) is their least-squares fit, and a model over configurations
//! learns the coefficients of J⁺ (n × 3), so that the closed loop q̇ = −k·Ĵ⁺(q)·u_hand needs
//! no kinematic model.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::reach::lwpr::{Lwpr, LwprConfig, LwprError};

/// J by least squares from the perturbations `(Δq, Δu)` (at least n of them, spanning the
/// joints); `None` when they do not span.
pub fn fit_jacobian(perturbations: &[(Vec<f64>, [f64; 3])]) -> Option<DMatrix<f64>> {
    let n = perturbations.first()?.0.len();
    if perturbations.len() < n || perturbations.iter().any(|(dq, _)| dq.len() != n) {
        return None;
    }
    let dq = DMatrix::from_fn(perturbations.len(), n, |i, j| perturbations[i].0[j]);
    let du = DMatrix::from_fn(perturbations.len(), 3, |i, j| perturbations[i].1[j]);
    // ΔU = ΔQ·Jᵀ: each row of J is a least-squares solve.
    let svd = dq.svd(true, true);
    if svd.singular_values.min() < 1e-9 * svd.singular_values.max() {
        return None;
    }
    let jt = svd.solve(&du, 1e-12).ok()?;
    Some(jt.transpose())
}

/// J⁺ (n × 3), the Moore–Penrose pseudo-inverse of `jacobian`.
pub fn pseudo_inverse(jacobian: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    jacobian.clone().pseudo_inverse(1e-9).ok()
}

/// What the models of an [`InverseJacobianMap`] learn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Learns {
    /// J⁺'s coefficients, the paper's choice.
    PseudoInverse,
    /// J's coefficients, Ĵ⁺ = pinv(Ĵ): J is smooth in the posture where J⁺ is not (its
    /// coefficients grow as 1/σ_min where depth is poorly seen).
    Jacobian,
}

/// A model of J⁺ over the arm's configurations: one LWPR per coefficient of J⁺, or of J.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct InverseJacobianMap {
    joints: usize,
    learns: Learns,
    models: Vec<Lwpr>,
}

impl InverseJacobianMap {
    /// An empty map for `lower`..`upper` (rad) of the arm's joints; `scale` is the typical
    /// size of a learnt coefficient (rad per pixel for J⁺, pixels per rad for J), LWPR's
    /// output normalisation. The fields are wide (init_d 4, half the joint box): J changes
    /// slowly with the posture, and a few hundred configurations cover a four-joint box only
    /// sparsely.
    pub fn new(lower: &[f64], upper: &[f64], scale: f64, learns: Learns) -> Result<InverseJacobianMap, LwprError> {
        let norm_in: Vec<f64> = lower.iter().zip(upper).map(|(l, u)| u - l).collect();
        let config =
            LwprConfig { init_d: 4.0, init_alpha: 10.0, norm_in, norm_out: scale, ..LwprConfig::new(lower.len()) };
        let models = (0..3 * lower.len()).map(|_| Lwpr::new(config.clone())).collect::<Result<_, _>>()?;
        Ok(InverseJacobianMap { joints: lower.len(), learns, models })
    }

    /// The map if it has one model over the joints per coefficient, every model checked.
    pub fn checked(self) -> Result<InverseJacobianMap, LwprError> {
        if self.models.len() != 3 * self.joints || self.models.iter().any(|m| m.inputs() != self.joints) {
            return Err(LwprError::Format(format!(
                "the J⁺ map needs {} models over {} joints",
                3 * self.joints,
                self.joints
            )));
        }
        let models = self.models.into_iter().map(Lwpr::checked).collect::<Result<_, _>>()?;
        Ok(InverseJacobianMap { models, ..self })
    }

    /// Joints the map is over.
    pub fn joints(&self) -> usize {
        self.joints
    }

    /// Configurations learnt (updates of each coefficient's model).
    pub fn updates(&self) -> u64 {
        self.models.first().map_or(0, Lwpr::updates)
    }

    /// Learns the Jacobian J (3 × n) measured at configuration `q`.
    pub fn update(&mut self, q: &[f64], jacobian: &DMatrix<f64>) -> Result<(), LwprError> {
        if jacobian.shape() != (3, self.joints) {
            return Err(LwprError::Input(format!("J must be 3 × {}, got {:?}", self.joints, jacobian.shape())));
        }
        let learnt = match self.learns {
            Learns::PseudoInverse => {
                pseudo_inverse(jacobian).ok_or_else(|| LwprError::Input("J has no pseudo-inverse".into()))?.transpose()
            }
            Learns::Jacobian => jacobian.clone(),
        };
        // Both as 3 × n, coefficient k at (k % 3, k / 3).
        for (k, model) in self.models.iter_mut().enumerate() {
            model.update(q, learnt[(k % 3, k / 3)])?;
        }
        Ok(())
    }

    /// Ĵ⁺(q) (n × 3).
    pub fn predict(&self, q: &[f64]) -> Result<DMatrix<f64>, LwprError> {
        let mut learnt = DMatrix::zeros(3, self.joints);
        for (k, model) in self.models.iter().enumerate() {
            learnt[(k % 3, k / 3)] = model.predict(q)?.value;
        }
        match self.learns {
            Learns::PseudoInverse => Ok(learnt.transpose()),
            Learns::Jacobian => {
                pseudo_inverse(&learnt).ok_or_else(|| LwprError::Input("Ĵ has no pseudo-inverse".into()))
            }
        }
    }

    /// The closed-loop joint velocity q̇ = −gain·Ĵ⁺(q)·u for the hand's image error `u`
    /// (pixels, [u_R, u_L, v_L] relative to the target's).
    pub fn velocity(&self, q: &[f64], u: &[f64; 3], gain: f64) -> Result<Vec<f64>, LwprError> {
        let v = self.predict(q)? * DVector::from_row_slice(u) * -gain;
        Ok(v.iter().copied().collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fit_recovers_a_linear_map_and_refuses_perturbations_that_do_not_span() {
        let truth = DMatrix::from_row_slice(
            3,
            4,
            &[200.0, -50.0, 10.0, 30.0, 180.0, 20.0, -40.0, 5.0, 0.0, 150.0, 60.0, -90.0],
        );
        let perturbations: Vec<(Vec<f64>, [f64; 3])> = (0..10)
            .map(|k| {
                let dq: Vec<f64> = (0..4).map(|j| 0.01 * (((k * 7 + j * 3) % 5) as f64 - 2.0)).collect();
                let du = &truth * DVector::from_row_slice(&dq);
                (dq, [du[0], du[1], du[2]])
            })
            .collect();
        let fitted = fit_jacobian(&perturbations).expect("spans");
        assert!((fitted - &truth).amax() < 1e-6);
        let inverse = pseudo_inverse(&truth).expect("pinv");
        assert!((&truth * &inverse - DMatrix::identity(3, 3)).amax() < 1e-9, "J·J⁺ = I");
        let flat: Vec<(Vec<f64>, [f64; 3])> =
            (0..10).map(|k| (vec![0.01 * k as f64, 0.0, 0.0, 0.0], [1.0; 3])).collect();
        assert!(fit_jacobian(&flat).is_none(), "one joint moved only");
    }
}
