//! The pose of every rendered link in a camera for one joint configuration: what the
//! renderer needs per hypothesis, computed without locks or allocation.

use nalgebra::Isometry3;

use crate::{Camera, Chain, ModelError, Robot};

/// One chain from a camera to each of a fixed list of links.
#[derive(Debug, Clone)]
pub struct LinkPoses {
    links: Vec<usize>,
    chains: Vec<Chain>,
}

impl LinkPoses {
    /// The chains from `camera`'s optical frame to each of `links` (link indices).
    pub fn new(robot: &Robot, camera: &Camera, links: &[usize]) -> Result<LinkPoses, ModelError> {
        let chains = links
            .iter()
            .map(|&link| {
                let name = &robot
                    .links()
                    .get(link)
                    .ok_or(ModelError::UnknownLink {
                        name: format!("#{link}"),
                        count: robot.links().len(),
                        suggestion: None,
                    })?
                    .name;
                Chain::from_camera(robot, camera, name)
            })
            .collect::<Result<_, _>>()?;
        Ok(LinkPoses { links: links.to_vec(), chains })
    }

    /// The link indices, in the order poses are written.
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

/// The links drawn for scoring (a subtree of the robot, e.g. the right arm from the upper
/// arm down), their meshes, and their poses in every camera.
#[derive(Debug, Clone)]
pub struct PartSet {
    /// Indices of the drawn links, each with a mesh, in the order of `meshes`.
    pub links: Vec<usize>,
    /// Each drawn link's mesh, in its link frame.
    pub meshes: Vec<crate::TriMesh>,
    per_camera: Vec<LinkPoses>,
}

impl PartSet {
    /// Every link with a mesh at or below the named links, seen by `cameras`.
    pub fn below<S: AsRef<str>>(robot: &Robot, cameras: &[Camera], roots: &[S]) -> Result<PartSet, ModelError> {
        let mut links = Vec::new();
        for root in roots {
            for link in robot.subtree_links(robot.link_index(root.as_ref())?) {
                if !links.contains(&link) {
                    links.push(link);
                }
            }
        }
        let meshes = robot.meshes_of(&links);
        let links: Vec<usize> = meshes.iter().map(|m| m.link).collect();
        let meshes = meshes.into_iter().map(|m| m.mesh.clone()).collect();
        let per_camera = cameras.iter().map(|c| LinkPoses::new(robot, c, &links)).collect::<Result<_, _>>()?;
        Ok(PartSet { links, meshes, per_camera })
    }

    /// The same parts with their meshes welded and simplified to about `budget` triangles
    /// together ([`crate::scoring_mesh::within_budget`]): for scoring, where only the outline
    /// counts; renders for people keep the full meshes.
    pub fn within_triangle_budget(mut self, budget: usize) -> PartSet {
        self.meshes = crate::scoring_mesh::within_budget(&self.meshes, budget);
        self
    }

    /// Triangles of all parts together.
    pub fn triangles(&self) -> usize {
        self.meshes.iter().map(|m| m.triangles.len()).sum()
    }

    /// The number of cameras the parts are posed in.
    pub fn cameras(&self) -> usize {
        self.per_camera.len()
    }

    /// Appends one hypothesis for the renderer: every part's pose in every camera
    /// (camera-major), `cameras × parts` poses.
    pub fn push_hypothesis(&self, q: &[f64], out: &mut Vec<Isometry3<f32>>) -> Result<(), ModelError> {
        for poses in &self.per_camera {
            let start = out.len();
            out.resize(start + self.links.len(), Isometry3::identity());
            poses.compute(q, &mut out[start..])?;
        }
        Ok(())
    }
}
