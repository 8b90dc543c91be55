//! The pose of every rendered link in a camera for one joint configuration: what the
//! renderer needs per hypothesis, computed without locks or allocation.

use nalgebra::Isometry3;

use super::{Camera, Chain, ModelError, Robot};

/// One chain from a camera to each of a fixed list of links.
#[derive(Debug, Clone)]
pub struct LinkPoses {
    links: Vec<usize>,
    chains: Vec<Chain>,
}

impl LinkPoses {
    pub fn new(robot: &Robot, camera: &Camera, links: &[usize]) -> Result<LinkPoses, ModelError> {
        let chains = links
            .iter()
            .map(|&link| {
                let name = &robot.links().get(link).ok_or(ModelError::UnknownLink { name: format!("#{link}"), count: robot.links().len() })?.name;
                Chain::from_camera(robot, camera, name)
            })
            .collect::<Result<_, _>>()?;
        Ok(LinkPoses { links: links.to_vec(), chains })
    }

    pub fn links(&self) -> &[usize] {
        &self.links
    }

    /// Writes `camera_from_link` of every link, in order, into `out`.
    pub fn compute(&self, q: &[f64], out: &mut [Isometry3<f32>]) -> Result<(), ModelError> {
        if out.len() != self.chains.len() {
            return Err(ModelError::Length { what: "link poses".into(), expected: self.chains.len(), got: out.len() });
        }
        for (chain, slot) in self.chains.iter().zip(out) {
            *slot = chain.forward(q)?.cast::<f32>();
        }
        Ok(())
    }
}
