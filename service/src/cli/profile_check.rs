//! `bodyschema profile check`: a profile against its robot, each problem on its own line as
//! `KEY: problem`, as many gathered as can be, failing when there is one.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use bodyschema_calib::control::gaze::GazeModel;
use bodyschema_model::{ArmProfile, Camera, Chain, IGNORED_VALUE, ModelError, ProfileSpec, Robot, RobotProfile};
use nalgebra::Point3;

use crate::robot_args::load_kinematics;

#[derive(Debug, clap::Args)]
pub struct CheckArgs {
    /// The robot's URDF (kinematics only: meshes are not needed)
    #[arg(value_name = "URDF")]
    pub(super) urdf: PathBuf,
    /// The profile to check
    #[arg(long, value_name = "FILE")]
    pub(super) profile: PathBuf,
    /// Folders holding ROS packages, `:`-separated (as for the other commands)
    #[arg(long, value_name = "DIR[:DIR...]")]
    pub(super) package_path: Vec<String>,
}

/// What `profile check` found: problems (`KEY: problem`, they fail the check) and notes.
#[derive(Debug, Default)]
struct Report {
    problems: Vec<String>,
    notes: Vec<String>,
}

impl Report {
    fn problem(&mut self, key: &str, message: impl std::fmt::Display) {
        self.problems.push(format!("{key}: {message}"));
    }

    /// Prints the problems and fails when there are any.
    fn finish(&self, profile: &Path) -> Result<()> {
        for note in &self.notes {
            println!("note: {note}");
        }
        for problem in &self.problems {
            println!("{problem}");
        }
        match self.problems.len() {
            0 => Ok(()),
            1 => bail!("{}: 1 problem", profile.display()),
            n => bail!("{}: {n} problems", profile.display()),
        }
    }
}

pub(super) fn check(args: CheckArgs) -> Result<()> {
    let mut report = Report::default();
    let text =
        std::fs::read_to_string(&args.profile).with_context(|| format!("cannot read {}", args.profile.display()))?;
    let spec = match parse_profile(&text) {
        Ok(spec) => spec,
        Err(problem) => {
            report.problems.push(problem);
            return report.finish(&args.profile);
        }
    };
    let (robot, mounted) = match load_checked_robot(&args, &spec) {
        Ok(loaded) => loaded,
        Err((key, error)) => {
            report.problem(&key, error);
            return report.finish(&args.profile);
        }
    };
    check_names(&spec, &robot, &mut report);
    check_ports(&spec, &robot, &mut report);
    check_boxes_and_torso(&spec, &mut report);
    if !mounted {
        // The cameras' rotation joints hang from the cameras' links: a link not in the URDF
        // (named above) leaves them nowhere to hang, and nothing more can be checked.
        report.problems.push(
            "head_calibration.camera_rotations: the cameras' rotation joints cannot be added while a camera's link is unknown".into(),
        );
        return report.finish(&args.profile);
    }
    let profile = match RobotProfile::from_spec(&spec, &robot, Some(&args.profile)) {
        Ok(profile) => profile,
        Err(error) => {
            add_load_error(&mut report, error, &robot);
            return report.finish(&args.profile);
        }
    };
    for (index, arm) in profile.arms.iter().enumerate() {
        check_arm_chain(&robot, &profile, index, arm, &mut report);
        check_hand_view(&robot, &profile, index, arm, &mut report);
    }
    if profile.arms.is_empty() {
        report.notes.push("the profile has no [[arms]]: calibrate, simulate and servo-sim need one".into());
    }
    if profile.cameras.is_empty() {
        report.notes.push("the profile has no cameras, so no hand's view is checked".into());
    }
    check_gaze(&robot, &profile, &mut report);
    if report.problems.is_empty() {
        print!("{}", summary(&robot, &profile, &spec, &args.profile));
    }
    report.finish(&args.profile)?;
    println!("profile OK");
    Ok(())
}

/// The profile's TOML, or one line naming where it does not parse.
fn parse_profile(text: &str) -> Result<ProfileSpec, String> {
    toml::from_str(text).map_err(|error| {
        let message = error.message().trim().replace('\n', "; ");
        match error.span() {
            Some(span) => {
                let before = text.get(..span.start).unwrap_or(text);
                let line = before.matches('\n').count() + 1;
                let column = before.chars().rev().take_while(|&c| c != '\n').count() + 1;
                format!("line {line}, column {column}: {message}")
            }
            None => format!("toml: {message}"),
        }
    })
}

/// The URDF with the profile's `[[attach]]` and the cameras' rotation joints, and whether
/// those could be added (a camera on an unknown link leaves them out, for the names to be
/// checked); on failure the key at fault and the error.
fn load_checked_robot(args: &CheckArgs, spec: &ProfileSpec) -> Result<(Robot, bool), (String, ModelError)> {
    let with_mounts = load_kinematics(&args.urdf, &args.package_path, spec.attachments());
    if with_mounts.is_err()
        && spec.rotates_cameras()
        && let Ok(robot) = load_kinematics(&args.urdf, &args.package_path, spec.attach.clone())
    {
        return Ok((robot, false));
    }
    with_mounts.map(|robot| (robot, true)).map_err(|error| {
        if let ModelError::Invalid { key, message } = error {
            return (key.clone(), ModelError::Invalid { key, message });
        }
        let urdf_alone_loads = load_kinematics(&args.urdf, &args.package_path, Vec::new()).is_ok();
        let key = if !spec.attachments().is_empty() && urdf_alone_loads { "attach" } else { "urdf" };
        (key.to_owned(), error)
    })
}

/// Every link and joint name of the profile, each problem with its key (loading stops at
/// the first; this gathers them all).
fn check_names(spec: &ProfileSpec, robot: &Robot, report: &mut Report) {
    let mut link = |key: String, name: &str| {
        if let Err(e) = robot.link_index(name) {
            report.problem(&key, e);
        }
    };
    if let Some(base) = &spec.base {
        link("base".into(), base);
    }
    for (i, arm) in spec.arms.iter().enumerate() {
        link(format!("arms[{i}].hand"), &arm.hand);
        for (k, tip) in arm.fingertips.iter().enumerate() {
            link(format!("arms[{i}].fingertips[{k}]"), tip);
        }
        for (k, from) in arm.render_from.iter().enumerate() {
            link(format!("arms[{i}].render_from[{k}]"), from);
        }
    }
    for (k, camera) in spec.cameras.iter().enumerate() {
        link(format!("cameras[{k}].link"), &camera.link);
    }
    let mut joints: Vec<(String, &str)> = Vec::new();
    for (i, arm) in spec.arms.iter().enumerate() {
        joints.extend(arm.joints.iter().enumerate().map(|(k, j)| (format!("arms[{i}].joints[{k}]"), j.as_str())));
    }
    if let Some(gaze) = &spec.gaze {
        for (key, joint) in [
            ("neck_yaw", &gaze.neck_yaw),
            ("neck_pitch", &gaze.neck_pitch),
            ("left_eye_pan", &gaze.left_eye_pan),
            ("right_eye_pan", &gaze.right_eye_pan),
        ] {
            joints.push((format!("gaze.{key}"), joint));
        }
        if let Some(tilt) = &gaze.eyes_tilt {
            joints.push(("gaze.eyes_tilt".into(), tilt));
        }
    }
    joints.extend(spec.torso.iter().enumerate().map(|(k, j)| (format!("torso[{k}]"), j.as_str())));
    if let Some(head) = &spec.head_calibration {
        joints
            .extend(head.joints.iter().enumerate().map(|(k, j)| (format!("head_calibration.joints[{k}]"), j.as_str())));
    }
    joints.extend(
        spec.calibrated_joints.iter().enumerate().map(|(k, j)| (format!("calibrated_joints[{k}]"), j.as_str())),
    );
    joints.extend(spec.couplings.iter().enumerate().map(|(k, c)| (format!("couplings[{k}].joint"), c.joint.as_str())));
    for (key, joint) in joints {
        if let Err(e) = robot.variable_index(joint) {
            report.problem(&key, e);
        }
    }
}

/// The coupled ports reach every joint they name: each coupling term is a value of one port,
/// each port value names a moving joint or feeds a coupling, and no joint is driven twice.
fn check_ports(spec: &ProfileSpec, robot: &Robot, report: &mut Report) {
    // Where each value lives: (value, port index, slot).
    let mut slots: Vec<(&str, usize, usize)> = Vec::new();
    for (p, port) in spec.ports.iter().enumerate() {
        if spec.ports[..p].iter().any(|other| other.name == port.name) {
            report.problem(&format!("ports[{p}].name"), format!("port '{}' is defined twice", port.name));
        }
        for (s, value) in port.values.iter().enumerate() {
            if value != IGNORED_VALUE && slots.iter().any(|(v, _, _)| v == value) {
                report.problem(&format!("ports[{p}].values[{s}]"), format!("value '{value}' appears twice"));
            }
            slots.push((value, p, s));
        }
    }
    let mut coupled: Vec<&str> = Vec::new();
    for (k, coupling) in spec.couplings.iter().enumerate() {
        let key = format!("couplings[{k}].terms");
        if coupling.terms.is_empty() {
            report.problem(&key, format!("the coupling of '{}' has no terms", coupling.joint));
        }
        let mut ports_used: Vec<usize> = Vec::new();
        for value in coupling.terms.keys() {
            match slots.iter().find(|(v, _, _)| v == value && value != IGNORED_VALUE) {
                Some(&(_, p, _)) if !ports_used.contains(&p) => ports_used.push(p),
                Some(_) => {}
                None => report.problem(&format!("{key}.{value}"), format!("no port reports '{value}'")),
            }
            coupled.push(value);
        }
        if ports_used.len() > 1 {
            let names: Vec<&str> = ports_used.iter().map(|&p| spec.ports[p].name.as_str()).collect();
            report.problem(&key, format!("mixes values of ports {}: a coupling reads one port", names.join(", ")));
        }
    }
    check_port_values(spec, robot, &coupled, report);
}

/// Each port value names a moving joint or feeds a coupling, and no joint is driven twice.
fn check_port_values(spec: &ProfileSpec, robot: &Robot, coupled: &[&str], report: &mut Report) {
    let mut driven: Vec<(usize, String)> = Vec::new();
    for (k, coupling) in spec.couplings.iter().enumerate() {
        let Ok(variable) = robot.variable_index(&coupling.joint) else { continue };
        match driven.iter().find(|(v, _)| *v == variable) {
            Some((_, by)) => report.problem(
                &format!("couplings[{k}].joint"),
                format!("joint '{}' is already driven by {by}", coupling.joint),
            ),
            None => driven.push((variable, format!("couplings[{k}]"))),
        }
    }
    for (p, port) in spec.ports.iter().enumerate() {
        for (s, value) in port.values.iter().enumerate() {
            if value == IGNORED_VALUE || coupled.contains(&value.as_str()) {
                continue;
            }
            let key = format!("ports[{p}].values[{s}]");
            let variable = match robot.variable_index(value) {
                Ok(variable) => variable,
                Err(e) => {
                    let message = format!("neither a moving joint ({e}) nor a value a coupling uses; `_` ignores it");
                    report.problem(&key, message);
                    continue;
                }
            };
            match driven.iter().find(|(v, _)| *v == variable) {
                Some((_, by)) => report.problem(&key, format!("joint '{value}' is already driven by {by}")),
                None => driven.push((variable, key)),
            }
        }
    }
}

/// Adds the error of loading the profile unless a problem already reported says the same.
fn add_load_error(report: &mut Report, error: ModelError, robot: &Robot) {
    let line = match error {
        ModelError::Profile { message, .. } => message,
        other => other.to_string(),
    };
    // Encoder errors name the URDF, not a key: they are the ports' problems.
    let urdf_prefix = format!("{}: ", robot.source().display());
    let (line, from_ports) = match line.strip_prefix(&urdf_prefix) {
        Some(message) => (format!("ports: {message}"), true),
        None => (line, false),
    };
    let message_of = |line: &str| line.split_once(": ").map_or(line.to_owned(), |(_, m)| m.to_owned());
    let repeated = report.problems.iter().any(|p| message_of(p) == message_of(&line));
    let ports_reported = report.problems.iter().any(|p| p.starts_with("ports") || p.starts_with("couplings"));
    let covered = repeated || (from_ports && ports_reported);
    if !covered {
        report.problems.push(line);
    }
}

/// The arm's chain connects the base to the hand and carries every arm joint.
fn check_arm_chain(robot: &Robot, profile: &RobotProfile, index: usize, arm: &ArmProfile, report: &mut Report) {
    let chain = match Chain::new(robot, &profile.base, &arm.hand) {
        Ok(chain) => chain,
        Err(e) => return report.problem(&format!("arms[{index}].hand"), e),
    };
    if chain.is_empty() {
        let message = format!("no moving joint between base '{}' and hand '{}'", profile.base, arm.hand);
        return report.problem(&format!("arms[{index}].hand"), message);
    }
    let on_chain: Vec<usize> = chain.variables().collect();
    for (k, joint) in arm.joints.iter().enumerate() {
        let key = format!("arms[{index}].joints[{k}]");
        match robot.variable_index(joint) {
            Ok(v) if on_chain.contains(&v) => {}
            Ok(_) => report.problem(
                &key,
                format!("joint '{joint}' is not on the chain from base '{}' to hand '{}'", profile.base, arm.hand),
            ),
            Err(e) => report.problem(&key, e),
        }
    }
}

/// Joint positions at an arm's reference pose (home positions with the `[arms.simulation]`
/// pose's port values applied) and `true`; home positions and `false` for an arm without one.
fn reference_positions(
    robot: &Robot,
    profile: &RobotProfile,
    arm: &ArmProfile,
) -> Result<(Vec<f64>, bool), ModelError> {
    let mut q = robot.home_positions();
    let Some(simulation) = &arm.simulation else { return Ok((q, false)) };
    for (port, values) in &simulation.pose_deg {
        profile.encoders.apply(port, values, &mut q)?;
    }
    Ok((q, true))
}

/// How a camera sees a point.
#[derive(Debug)]
enum Sight {
    /// Inside the image, at this pixel.
    Inside(f64, f64),
    /// Out of view, for the reason given.
    Outside(String),
}

/// How a camera sees a link's origin at joint positions `q`.
fn link_sight(robot: &Robot, camera: &Camera, link: &str, q: &[f64]) -> Result<Sight, ModelError> {
    let pose = Chain::from_camera(robot, camera, link)?.forward(q)?;
    let k = camera.intrinsics;
    Ok(match k.project(&Point3::from(pose.translation.vector)) {
        Some(p) if k.contains(&p) => Sight::Inside(p.x, p.y),
        Some(p) => Sight::Outside(format!(
            "it projects to ({:.1}, {:.1}) px, outside the {}x{} image",
            p.x, p.y, k.width, k.height
        )),
        None => Sight::Outside("it is behind the camera".into()),
    })
}

/// Every camera sees the arm's hand at its reference pose (at home positions, noted only,
/// for an arm without one: a hand hanging at the robot's side is out of view there).
fn check_hand_view(robot: &Robot, profile: &RobotProfile, index: usize, arm: &ArmProfile, report: &mut Report) {
    let key = format!("arms[{index}].simulation.pose_deg");
    let (q, at_reference) = match reference_positions(robot, profile, arm) {
        Ok(found) => found,
        Err(e) => return report.problem(&key, e),
    };
    let (mut seen, mut unseen) = (Vec::new(), Vec::new());
    for camera in &profile.cameras {
        match link_sight(robot, camera, &arm.hand, &q) {
            Ok(Sight::Inside(u, v)) => seen.push(format!("{} at ({u:.0}, {v:.0}) px", camera.name)),
            Ok(Sight::Outside(why)) => {
                unseen.push(format!("camera '{}' does not see hand '{}' ({why})", camera.name, arm.hand))
            }
            Err(e) => return report.problem(&format!("arms[{index}].hand"), e),
        }
    }
    if at_reference {
        for problem in unseen {
            report.problem(&key, format!("arm '{}' at its reference pose: {problem}", arm.name));
        }
    } else if !unseen.is_empty() {
        report.notes.push(format!(
            "arms[{index}]: arm '{}' has no [arms.simulation] pose_deg, so its hand is checked at home positions, \
             where {}",
            arm.name,
            unseen.join("; ")
        ));
    }
    if !seen.is_empty() {
        let pose = if at_reference { "its reference pose" } else { "home positions" };
        report.notes.push(format!("arm '{}' at {pose}: hand '{}' seen by {}", arm.name, arm.hand, seen.join(", ")));
    }
}

/// The gaze model builds from the profile.
fn check_gaze(robot: &Robot, profile: &RobotProfile, report: &mut Report) {
    if profile.gaze.is_some()
        && let Err(e) = GazeModel::from_profile(robot, profile)
    {
        report.problem("gaze", e);
    }
}

/// Each gaze box names an arm of the profile and the torso has three joints (or none).
fn check_boxes_and_torso(spec: &ProfileSpec, report: &mut Report) {
    let arms: Vec<&str> = spec.arms.iter().map(|a| a.name.as_str()).collect();
    let boxes = spec.gaze.iter().flat_map(|g| g.boxes.keys());
    for name in boxes.filter(|name| !arms.contains(&name.as_str())) {
        let known = if arms.is_empty() { "none".to_owned() } else { arms.join(", ") };
        report.problem(&format!("gaze.box.{name}"), format!("no arm named '{name}' (the profile's arms: {known})"));
    }
    if !spec.torso.is_empty() && spec.torso.len() != 3 {
        report.problem("torso", format!("expected 3 joints (yaw, pitch, roll), got {}", spec.torso.len()));
    }
}

/// Arms, cameras, ports and gaze of a sound profile, in a few lines.
fn summary(robot: &Robot, profile: &RobotProfile, spec: &ProfileSpec, path: &Path) -> String {
    let mut out = format!("profile '{}' ({}) for robot '{}'\n", profile.name, path.display(), robot.name());
    let arms: Vec<String> = profile
        .arms
        .iter()
        .map(|a| {
            let tips = match a.fingertips.len() {
                1 => "1 fingertip".to_owned(),
                n => format!("{n} fingertips"),
            };
            format!("{} ({} joints, hand {}, {tips})", a.name, a.joints.len(), a.hand)
        })
        .collect();
    out += &format!("  arms:    {}\n", if arms.is_empty() { "none".into() } else { arms.join(", ") });
    let cameras: Vec<String> = profile
        .cameras
        .iter()
        .map(|c| {
            // The link the profile puts it on (a rotated camera hangs from its rotation joints).
            let declared = spec.cameras.iter().find(|s| s.name == c.name).map(|s| s.link.as_str());
            let link = declared.unwrap_or(&robot.links()[c.link].name);
            format!("{} on {link} {}x{}", c.name, c.intrinsics.width, c.intrinsics.height)
        })
        .collect();
    out += &format!("  cameras: {}\n", if cameras.is_empty() { "none".into() } else { cameras.join(", ") });
    let ports: Vec<String> = profile
        .encoders
        .port_names()
        .map(|p| format!("{p} ({})", profile.encoders.port_values(p).map_or(0, <[String]>::len)))
        .collect();
    out += &format!("  ports:   {}\n", if ports.is_empty() { "none".into() } else { ports.join(", ") });
    if let Some(gaze) = &profile.gaze {
        out += &format!("  gaze:    {}\n", gaze.joints.join(", "));
    }
    if let Some(head) = &profile.head_calibration {
        let rotated = if head.rotated_cameras.is_empty() {
            String::new()
        } else {
            format!(" and the rotations of cameras {}", head.rotated_cameras.join(", "))
        };
        let joints = if head.joints.is_empty() { "no joints".to_owned() } else { head.joints.join(", ") };
        out += &format!(
            "  head calibration (--calibrate-head): offsets of {joints}{rotated}, within ±{}°\n",
            head.max_offset_deg
        );
    }
    out
}
