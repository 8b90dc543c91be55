//! Reading a URDF into a [`Robot`]: structure checks, the collapse of fixed joints into
//! moving bodies, and the loading of visual meshes (STL, COLLADA, OBJ, or URDF primitives).

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};

use crate::mesh::{self, TriMesh};
use crate::profile::AttachSpec;
use crate::{Body, Joint, JointKind, JointLimits, Link, LinkMesh, ModelError, Motion, PackagePath, Robot};

/// How to load a robot description.
#[derive(Debug, Clone)]
pub struct LoadOptions {
    /// Where `package://` mesh references are looked up.
    pub package_path: PackagePath,
    /// Load visual meshes; kinematics-only users can skip the I/O.
    pub meshes: bool,
    /// Links and joints added to the description (a profile's `[[attach]]`), in order.
    pub attachments: Vec<AttachSpec>,
}

impl Default for LoadOptions {
    fn default() -> Self {
        LoadOptions { package_path: PackagePath::from_cli_and_env(&[]), meshes: true, attachments: Vec::new() }
    }
}

/// Segments used to triangulate URDF primitives: enough for a smooth silhouette at 320×240.
const PRIMITIVE_SEGMENTS: usize = 24;

pub(super) fn load(path: &Path, options: &LoadOptions) -> Result<Robot, ModelError> {
    let xml = std::fs::read_to_string(path).map_err(|source| ModelError::Io { path: path.to_owned(), source })?;
    parse(&xml, path, options)
}

pub(super) fn parse(xml: &str, source: &Path, options: &LoadOptions) -> Result<Robot, ModelError> {
    let mut description = urdf_rs::read_from_string(xml)
        .map_err(|e| ModelError::MalformedUrdf { path: source.to_owned(), message: e.to_string() })?;
    for (index, attachment) in options.attachments.iter().enumerate() {
        let (link, joint) = attachment.to_urdf(index)?;
        description.links.push(link);
        description.joints.push(joint);
    }
    let structure = |message: String| ModelError::Structure { path: source.to_owned(), message };

    let mut link_index = HashMap::new();
    for (i, link) in description.links.iter().enumerate() {
        if link_index.insert(link.name.as_str(), i).is_some() {
            return Err(structure(format!("link '{}' is defined twice", link.name)));
        }
    }
    if description.links.is_empty() {
        return Err(structure("the robot has no links".into()));
    }

    let mut joints = Vec::with_capacity(description.joints.len());
    let mut parent_joint: Vec<Option<usize>> = vec![None; description.links.len()];
    let mut variables = Vec::new();
    for (i, j) in description.joints.iter().enumerate() {
        let joint = read_joint(j, &link_index, source, &mut variables, i)?;
        if let Some(previous) = parent_joint[joint.child_link] {
            return Err(structure(format!(
                "link '{}' is the child of both joint '{}' and joint '{}'",
                j.child.link, description.joints[previous].name, j.name
            )));
        }
        parent_joint[joint.child_link] = Some(i);
        joints.push(joint);
    }

    let roots: Vec<usize> = (0..description.links.len()).filter(|&l| parent_joint[l].is_none()).collect();
    let root = match roots.as_slice() {
        [root] => *root,
        [] => return Err(structure("every link has a parent joint: the joints form a cycle".into())),
        many => {
            let names: Vec<&str> = many.iter().take(5).map(|&l| description.links[l].name.as_str()).collect();
            return Err(structure(format!(
                "the robot has {} root links ({}{}); a URDF must form one tree",
                many.len(),
                names.join(", "),
                if many.len() > 5 { ", ..." } else { "" }
            )));
        }
    };

    let (links, bodies) = collapse_tree(&description.links, &joints, &parent_joint, root).map_err(|unreached| {
        structure(format!("link '{}' is not connected to the root", description.links[unreached].name))
    })?;

    let meshes =
        if options.meshes { load_meshes(&description.links, source, &options.package_path)? } else { Vec::new() };

    Ok(Robot { name: description.name, source: source.to_owned(), links, joints, variables, bodies, meshes })
}

fn read_joint(
    j: &urdf_rs::Joint,
    link_index: &HashMap<&str, usize>,
    source: &Path,
    variables: &mut Vec<usize>,
    index: usize,
) -> Result<Joint, ModelError> {
    let invalid =
        |message: String| ModelError::InvalidJoint { path: source.to_owned(), joint: j.name.clone(), message };
    let link = |name: &str, role: &str| {
        link_index.get(name).copied().ok_or_else(|| invalid(format!("{role} link '{name}' is not defined")))
    };
    let parent_link = link(&j.parent.link, "parent")?;
    let child_link = link(&j.child.link, "child")?;
    let parent_from_joint =
        pose(&j.origin).map_err(|field| invalid(format!("origin {field} is not a finite number")))?;

    let kind = match j.joint_type {
        urdf_rs::JointType::Revolute => JointKind::Revolute,
        urdf_rs::JointType::Continuous => JointKind::Continuous,
        urdf_rs::JointType::Prismatic => JointKind::Prismatic,
        urdf_rs::JointType::Fixed => JointKind::Fixed,
        ref other => {
            return Err(invalid(format!(
                "type {other:?} is not supported (use revolute, continuous, prismatic or fixed)"
            )));
        }
    };
    let axis_raw = Vector3::from(j.axis.xyz.0);
    let axis = if kind == JointKind::Fixed {
        Vector3::z_axis()
    } else {
        Unit::try_new(axis_raw, 1e-9)
            .filter(|_| axis_raw.iter().all(|v| v.is_finite()))
            .ok_or_else(|| invalid(format!("axis {:?} is not a finite non-zero vector", j.axis.xyz.0)))?
    };

    let limit = &j.limit;
    let limits = match kind {
        JointKind::Continuous | JointKind::Fixed => {
            JointLimits { lower: f64::NEG_INFINITY, upper: f64::INFINITY, velocity: limit.velocity }
        }
        JointKind::Revolute | JointKind::Prismatic => {
            if limit.lower.is_nan() || limit.upper.is_nan() || limit.lower > limit.upper {
                return Err(invalid(format!("limits lower={} upper={} are not an interval", limit.lower, limit.upper)));
            }
            JointLimits { lower: limit.lower, upper: limit.upper, velocity: limit.velocity }
        }
    };
    let variable = (kind != JointKind::Fixed).then(|| {
        variables.push(index);
        variables.len() - 1
    });
    Ok(Joint { name: j.name.clone(), kind, parent_link, child_link, parent_from_joint, axis, limits, variable })
}

/// A URDF `<origin>` as an isometry (rpy: fixed-axis roll about x, then pitch about y, then
/// yaw about z); on a non-finite value, the name of the field.
fn pose(p: &urdf_rs::Pose) -> Result<Isometry3<f64>, &'static str> {
    if !p.xyz.0.iter().all(|v| v.is_finite()) {
        return Err("xyz");
    }
    if !p.rpy.0.iter().all(|v| v.is_finite()) {
        return Err("rpy");
    }
    let [x, y, z] = p.xyz.0;
    let [roll, pitch, yaw] = p.rpy.0;
    Ok(Isometry3::from_parts(Translation3::new(x, y, z), UnitQuaternion::from_euler_angles(roll, pitch, yaw)))
}

/// Walks the tree from the root and folds every fixed joint into the body above it, so that
/// forward kinematics only visits moving joints. Returns the unreached link on failure.
fn collapse_tree(
    urdf_links: &[urdf_rs::Link],
    joints: &[Joint],
    parent_joint: &[Option<usize>],
    root: usize,
) -> Result<(Vec<Link>, Vec<Body>), usize> {
    let mut children: Vec<Vec<usize>> = vec![Vec::new(); urdf_links.len()];
    for (j, joint) in joints.iter().enumerate() {
        children[joint.parent_link].push(j);
    }
    let mut attachment: Vec<Option<(usize, Isometry3<f64>)>> = vec![None; urdf_links.len()];
    let mut bodies = vec![Body { parent: None, parent_from_joint: Isometry3::identity(), motion: None }];
    attachment[root] = Some((0, Isometry3::identity()));
    // Depth-first, so that a body's parent always precedes it.
    let mut stack = vec![root];
    while let Some(link) = stack.pop() {
        let Some((body, body_from_link)) = attachment[link] else { continue };
        for &j in children[link].iter().rev() {
            let joint = &joints[j];
            let body_from_joint = body_from_link * joint.parent_from_joint;
            attachment[joint.child_link] = Some(match joint.variable {
                None => (body, body_from_joint),
                Some(variable) => {
                    bodies.push(Body {
                        parent: Some(body),
                        parent_from_joint: body_from_joint,
                        motion: Some(Motion {
                            variable,
                            prismatic: joint.kind == JointKind::Prismatic,
                            axis: joint.axis,
                        }),
                    });
                    (bodies.len() - 1, Isometry3::identity())
                }
            });
            stack.push(joint.child_link);
        }
    }
    let links = urdf_links
        .iter()
        .enumerate()
        .map(|(i, l)| {
            let (body, body_from_link) = attachment[i].ok_or(i)?;
            Ok(Link { name: l.name.clone(), parent_joint: parent_joint[i], body, body_from_link })
        })
        .collect::<Result<Vec<_>, usize>>()?;
    Ok((links, bodies))
}

fn load_meshes(
    urdf_links: &[urdf_rs::Link],
    source: &Path,
    package_path: &PackagePath,
) -> Result<Vec<LinkMesh>, ModelError> {
    let urdf_dir = source.parent().unwrap_or(Path::new("."));
    // Real descriptions reuse one mesh file on many links (skin patches, phalanges).
    let mut file_cache: HashMap<PathBuf, TriMesh> = HashMap::new();
    let mut out = Vec::new();
    for (index, link) in urdf_links.iter().enumerate() {
        let mut merged = TriMesh::default();
        let mut color = None;
        for visual in &link.visual {
            let mesh_error = |filename: &str, reason: String| ModelError::Mesh {
                urdf: source.to_owned(),
                link: link.name.clone(),
                filename: filename.to_owned(),
                reason,
            };
            let mut part = match &visual.geometry {
                urdf_rs::Geometry::Mesh { filename, scale } => {
                    let path = package_path.resolve(filename, urdf_dir).map_err(|r| mesh_error(filename, r))?;
                    let mut part = match file_cache.get(&path) {
                        Some(cached) => cached.clone(),
                        None => {
                            let loaded = read_mesh_file(&path).map_err(|r| mesh_error(filename, r))?;
                            file_cache.insert(path.clone(), loaded.clone());
                            loaded
                        }
                    };
                    if let Some(scale) = scale {
                        let s = Vector3::from(scale.0);
                        if !s.iter().all(|v| v.is_finite()) {
                            return Err(mesh_error(filename, format!("scale {:?} is not finite", scale.0)));
                        }
                        part.scale(s);
                    }
                    part
                }
                urdf_rs::Geometry::Box { size } => mesh::cuboid(size.0),
                urdf_rs::Geometry::Cylinder { radius, length } => mesh::cylinder(*radius, *length, PRIMITIVE_SEGMENTS),
                urdf_rs::Geometry::Capsule { radius, length } => mesh::capsule(*radius, *length, PRIMITIVE_SEGMENTS),
                urdf_rs::Geometry::Sphere { radius } => {
                    mesh::sphere(*radius, PRIMITIVE_SEGMENTS / 2, PRIMITIVE_SEGMENTS)
                }
            };
            let origin = pose(&visual.origin)
                .map_err(|field| mesh_error("<visual>", format!("origin {field} is not a finite number")))?;
            part.transform(&origin);
            merged.append(&part);
            if color.is_none() {
                color = visual.material.as_ref().and_then(|m| m.color.as_ref()).map(|c| c.rgba.0.map(|v| v as f32));
            }
        }
        if !merged.triangles.is_empty() {
            out.push(LinkMesh { link: index, mesh: merged, color });
        }
    }
    Ok(out)
}

/// Reads one mesh file (binary or ASCII STL, COLLADA with its `<unit>`, OBJ), all its
/// sub-meshes merged; rejects files without triangles or with non-finite vertices.
fn read_mesh_file(path: &Path) -> Result<TriMesh, String> {
    let scene = mesh_loader::Loader::default()
        .merge_meshes(true)
        .load(path)
        .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    let mut out = TriMesh::default();
    for m in scene.meshes {
        let part = TriMesh { vertices: m.vertices, triangles: m.faces };
        if part.triangles.iter().flatten().any(|&i| i as usize >= part.vertices.len()) {
            return Err(format!("{} has a face that indexes past its vertices", path.display()));
        }
        out.append(&part);
    }
    if out.triangles.is_empty() {
        return Err(format!("{} has no triangles", path.display()));
    }
    if let Some(bad) = out.vertices.iter().position(|v| !v.iter().all(|c| c.is_finite())) {
        return Err(format!("{}: vertex {bad} is not finite", path.display()));
    }
    Ok(out)
}
