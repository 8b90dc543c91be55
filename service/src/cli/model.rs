//! `bodyschema model info` and `bodyschema model fk`.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use bodyschema_model::Chain;
use nalgebra::{Isometry3, Point3};
use serde_json::json;

use crate::loaded_robot::{LoadedRobot, joint_limits_deg};
use crate::robot_args::{ConfigurationArgs, RobotArgs};

#[derive(Debug, clap::Subcommand)]
pub enum ModelCommand {
    /// Links, joints with limits, meshes, cameras and encoder ports of a robot
    Info {
        #[command(flatten)]
        robot: RobotArgs,
        /// Also write the report as JSON ("-" for stdout)
        #[arg(long, value_name = "FILE")]
        json: Option<PathBuf>,
    },
    /// The pose of one frame in another (and its Jacobian) at a joint configuration
    Fk {
        #[command(flatten)]
        robot: RobotArgs,
        /// Base frame: a link name or camera:NAME
        #[arg(long, default_value = "camera:left")]
        from: String,
        /// End frame: a link name [default: the hand of the profile's first arm]
        #[arg(long)]
        to: Option<String>,
        #[command(flatten)]
        configuration: ConfigurationArgs,
        /// Print the geometric Jacobian too
        #[arg(long)]
        jacobian: bool,
        #[arg(long, value_name = "FILE")]
        json: Option<PathBuf>,
    },
}

pub(super) fn run(command: ModelCommand) -> Result<()> {
    match command {
        ModelCommand::Info { robot, json } => {
            let loaded = robot.load(true)?;
            // With `--json -` stdout carries the JSON alone, for scripts.
            if json.as_deref() != Some(std::path::Path::new("-")) {
                print!("{}", info_text(&loaded));
            }
            if let Some(path) = json {
                crate::results::write_json(&path, &info_json(&loaded))?;
            }
            Ok(())
        }
        ModelCommand::Fk { robot, from, to, configuration, jacobian, json } => {
            let loaded = robot.load(false)?;
            let q = configuration.positions(&loaded)?;
            let to = match to {
                Some(to) => to,
                None => loaded
                    .profile
                    .arm("")
                    .context("--to (the profile has no arm whose hand is the default)")?
                    .hand
                    .clone(),
            };
            fk(&loaded, &from, &to, &q, jacobian, json)
        }
    }
}

fn info_text(loaded: &LoadedRobot) -> String {
    let LoadedRobot { robot, profile } = loaded;
    let moving: Vec<_> = robot.joints().iter().filter(|j| j.variable.is_some()).collect();
    let triangles: usize = robot.meshes().iter().map(|m| m.mesh.triangles.len()).sum();
    let mut out = format!("robot '{}' from {}\n", robot.name(), robot.source().display());
    out += &format!(
        "  {} links, {} joints ({} moving, {} fixed), {} moving bodies after collapsing fixed joints\n",
        robot.links().len(),
        robot.joints().len(),
        moving.len(),
        robot.joints().len() - moving.len(),
        robot.body_count()
    );
    out += &format!("  {} meshes, {} triangles\n", robot.meshes().len(), triangles);
    out += "links:\n";
    out += &wrap(robot.links().iter().map(|l| l.name.as_str()), 96);
    out += "joints (limits in degrees; metres for prismatic):\n";
    for joint in &moving {
        let (lo, hi) = joint_limits_deg(joint);
        let show = |v: Option<f64>| v.map_or("none".to_owned(), |v| format!("{v:.1}"));
        out += &format!("  {:<22} {:<10} {:>8} .. {:<8}\n", joint.name, joint.kind.as_str(), show(lo), show(hi));
    }
    out += "cameras:\n";
    if profile.cameras.is_empty() {
        out += "  none (add a profile with [[cameras]], or --camera NAME=LINK@x,y,z,r,p,y)\n";
    }
    for c in &profile.cameras {
        let k = c.intrinsics;
        out += &format!(
            "  {:<8} on {:<14} {}x{} fx {} fy {} cx {} cy {}\n",
            c.name,
            robot.links()[c.link].name,
            k.width,
            k.height,
            k.fx,
            k.fy,
            k.cx,
            k.cy
        );
    }
    out += "encoder ports:\n";
    for port in profile.encoders.port_names() {
        let values = profile.encoders.port_values(port).map(|v| v.join(", ")).unwrap_or_default();
        out += &format!("  {port:<10} [{values}]\n");
    }
    if !profile.calibrated_joints.is_empty() {
        out += &format!("calibrated joints by default: {}\n", profile.calibrated_joints.names().join(", "));
    }
    out
}

/// Names separated by commas, in indented lines of at most `width` characters.
fn wrap<'a>(names: impl Iterator<Item = &'a str>, width: usize) -> String {
    let mut out = String::new();
    let mut line = String::new();
    for name in names {
        if !line.is_empty() && line.len() + name.len() + 2 > width {
            out += &format!("  {line},\n");
            line.clear();
        }
        if !line.is_empty() {
            line += ", ";
        }
        line += name;
    }
    if !line.is_empty() {
        out += &format!("  {line}\n");
    }
    out
}

fn info_json(loaded: &LoadedRobot) -> serde_json::Value {
    let LoadedRobot { robot, profile } = loaded;
    let joints: Vec<_> = robot
        .joints()
        .iter()
        .filter(|j| j.variable.is_some())
        .map(|j| {
            let (lower, upper) = joint_limits_deg(j);
            json!({
                "name": j.name,
                "type": j.kind.as_str(),
                "parent": robot.links()[j.parent_link].name,
                "child": robot.links()[j.child_link].name,
                "lower_deg": lower,
                "upper_deg": upper,
                "velocity_deg_s": j.limits.velocity.to_degrees(),
            })
        })
        .collect();
    let meshes: Vec<_> = robot
        .meshes()
        .iter()
        .map(|m| json!({"link": robot.links()[m.link].name, "vertices": m.mesh.vertices.len(), "triangles": m.mesh.triangles.len()}))
        .collect();
    let cameras: Vec<_> = profile
        .cameras
        .iter()
        .map(|c| {
            let k = c.intrinsics;
            json!({
                "name": c.name,
                "link": robot.links()[c.link].name,
                "width": k.width, "height": k.height, "fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy,
            })
        })
        .collect();
    let ports: Vec<_> = profile
        .encoders
        .port_names()
        .map(|p| json!({"name": p, "values": profile.encoders.port_values(p).unwrap_or_default()}))
        .collect();
    json!({
        "robot": robot.name(),
        "source": robot.source().display().to_string(),
        "links": robot.links().iter().map(|l| l.name.as_str()).collect::<Vec<_>>(),
        "joints": joints,
        "fixed_joints": robot.joints().len() - robot.dof(),
        "bodies": robot.body_count(),
        "meshes": meshes,
        "triangles": robot.meshes().iter().map(|m| m.mesh.triangles.len()).sum::<usize>(),
        "cameras": cameras,
        "encoder_ports": ports,
        "calibrated_joints": profile.calibrated_joints.names(),
        "base": profile.base,
        "arms": profile.arms.iter().map(|a| json!({
            "name": a.name,
            "joints": a.joints,
            "hand": a.hand,
            "fingertips": a.fingertips,
            "render_from": a.render_from,
            "port": a.port,
        })).collect::<Vec<_>>(),
        "scoring_triangles": profile.scoring_triangles(),
        "filter_triangles": profile.filter_triangles,
    })
}

fn fk(
    loaded: &LoadedRobot,
    from: &str,
    to: &str,
    q: &[f64],
    with_jacobian: bool,
    json_path: Option<PathBuf>,
) -> Result<()> {
    let robot = &loaded.robot;
    let camera = match from.strip_prefix("camera:") {
        Some(name) => Some(loaded.profile.camera(name)?),
        None => None,
    };
    let chain = match camera {
        Some(camera) => Chain::from_camera(robot, camera, to)?,
        None => Chain::new(robot, from, to)?,
    };
    let pose: Isometry3<f64> = chain.forward(q)?;
    let (roll, pitch, yaw) = pose.rotation.euler_angles();
    let t = pose.translation.vector;
    println!("{} -> {}: {} joints on the chain", chain.base(), chain.end(), chain.len());
    println!("  position [m]   {:+.5} {:+.5} {:+.5}", t.x, t.y, t.z);
    println!("  rpy [deg]      {:+.3} {:+.3} {:+.3}", roll.to_degrees(), pitch.to_degrees(), yaw.to_degrees());
    let pixel = camera.and_then(|c| c.intrinsics.project(&Point3::from(t)).map(|p| (p, c.intrinsics.contains(&p))));
    if let Some((p, inside)) = pixel {
        println!("  projects to    ({:.2}, {:.2}) px{}", p.x, p.y, if inside { "" } else { ", outside the image" });
    }
    let jacobian = if with_jacobian { Some(chain.jacobian(q)?) } else { None };
    if let Some(j) = &jacobian {
        let names: Vec<&str> = chain.variables().map(|v| robot.variable_joint(v).name.as_str()).collect();
        println!("  Jacobian [v; w] in the base frame, columns: {}", names.join(", "));
        for row in j.row_iter() {
            let cells: Vec<String> = row.iter().map(|v| format!("{v:+.4}")).collect();
            println!("    {}", cells.join(" "));
        }
    }
    if let Some(path) = json_path {
        if !t.iter().all(|v| v.is_finite()) {
            bail!("the pose is not finite");
        }
        let value = json!({
            "from": chain.base(), "to": chain.end(),
            "joints": chain.variables().map(|v| robot.variable_joint(v).name.clone()).collect::<Vec<_>>(),
            "position_m": [t.x, t.y, t.z],
            "rpy_deg": [roll.to_degrees(), pitch.to_degrees(), yaw.to_degrees()],
            "matrix": pose.to_homogeneous().row_iter().map(|r| r.iter().copied().collect::<Vec<_>>()).collect::<Vec<_>>(),
            "pixel": pixel.map(|(p, _)| [p.x, p.y]),
            "jacobian": jacobian.map(|j| j.row_iter().map(|r| r.iter().copied().collect::<Vec<_>>()).collect::<Vec<_>>()),
        });
        crate::results::write_json(&path, &value)?;
    }
    Ok(())
}
