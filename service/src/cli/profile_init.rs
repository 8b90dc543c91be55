//! `bodyschema profile init`: the model's guesses (`bodyschema_model::profile_draft`)
//! written out as a profile draft that marks every guess (`# guess: ...`) and every key it
//! could not fill (`# TODO: ...`).

use std::path::PathBuf;

use anyhow::{Context, Result};
use bodyschema_model::profile_draft::{CameraSource, Draft, FoundArm, GUESSED_INTRINSICS, find_draft};
use bodyschema_model::{IGNORED_VALUE, ProfileSpec, Robot, RobotProfile};

use crate::robot_args::load_kinematics;

#[derive(Debug, clap::Args)]
pub struct InitArgs {
    /// The robot's URDF (kinematics only: meshes are not needed)
    #[arg(value_name = "URDF")]
    pub(super) urdf: PathBuf,
    /// Write the draft here [default: stdout]
    #[arg(long, value_name = "FILE")]
    pub(super) out: Option<PathBuf>,
    /// Folders holding ROS packages, `:`-separated (as for the other commands)
    #[arg(long, value_name = "DIR[:DIR...]")]
    pub(super) package_path: Vec<String>,
}

pub(super) fn init(args: InitArgs) -> Result<()> {
    // The model's errors name the file already (and repeat their source): keep one message.
    let robot = load_kinematics(&args.urdf, &args.package_path, Vec::new())
        .map_err(|e| anyhow::anyhow!("cannot draft a profile: {e}"))?;
    let draft = find_draft(&robot, &args.urdf);
    let text = draft_toml(&draft);
    if let Err(problem) = draft_loads(&text, &robot) {
        tracing::warn!("the draft does not load as it is: {problem}");
    }
    let (guesses, todos) = (text.matches("# guess:").count(), text.matches("# TODO:").count());
    match &args.out {
        Some(path) => {
            std::fs::write(path, &text).with_context(|| format!("cannot write {}", path.display()))?;
            println!(
                "wrote {} ({guesses} guesses and {todos} TODOs marked; check it with `bodyschema profile check`)",
                path.display()
            );
        }
        None => print!("{text}"),
    }
    Ok(())
}

/// Whether the draft's text loads as a profile of `robot` (it should: a self-check).
fn draft_loads(text: &str, robot: &Robot) -> Result<(), String> {
    let spec: ProfileSpec = toml::from_str(text).map_err(|e| e.message().to_owned())?;
    RobotProfile::from_spec(&spec, robot, None).map(|_| ()).map_err(|e| e.to_string())
}

/// A TOML string.
fn quoted(text: &str) -> String {
    toml::Value::String(text.to_owned()).to_string()
}

/// A TOML array of strings.
fn string_list<S: AsRef<str>>(items: &[S]) -> String {
    format!("[{}]", items.iter().map(|s| quoted(s.as_ref())).collect::<Vec<_>>().join(", "))
}

/// A TOML array of `count` zeros.
fn zeros(count: usize) -> String {
    format!("[{}]", vec!["0.0"; count].join(", "))
}

fn draft_toml(draft: &Draft) -> String {
    let mut out = draft_header(draft);
    out += &draft_gaze(draft);
    for arm in &draft.arms {
        out += &draft_arm(draft, arm);
    }
    for side in &draft.sides_without_arm {
        out += &format!(
            "\n# TODO: [[arms]] {side}: no hand link of this side (r_hand/l_hand, right_hand/left_hand, or one named \
             like a hand, gripper or wrist with the side's prefix) with moving joints of the side above it\n"
        );
    }
    out += &draft_cameras(draft);
    out += &draft_ports(draft);
    out
}

fn draft_header(draft: &Draft) -> String {
    let urdf = draft.urdf.file_name().map_or_else(|| draft.urdf.display().to_string(), |f| f.to_string_lossy().into());
    let mut out = format!(
        "# A draft robot profile for '{}', written by `bodyschema profile init` from {urdf}.\n\
         # Review every `# guess:`, fill every `# TODO:`, then run\n\
         #   bodyschema profile check URDF --profile FILE\n\
         # calibrated_joints is omitted: it defaults to the first arm's joints.\n\n",
        draft.robot_name
    );
    out += &format!("name = {}\n", quoted(&draft.robot_name));
    if draft.base_guessed {
        out += "# guess: the URDF's root link (no root_link or base_link)\n";
    }
    out += &format!("base = {}\n", quoted(&draft.base));
    let torso: Vec<&String> = draft.torso.iter().flatten().collect();
    match torso.len() {
        3 => out += &format!("torso = {}\n", string_list(&torso)),
        _ => {
            out += "# TODO: torso: the three joints that carry the head (yaw, pitch, roll); the URDF has no \
                    torso_yaw, torso_pitch and torso_roll\n";
            if !torso.is_empty() {
                out += &format!("# torso = {}\n", string_list(&torso));
            }
        }
    }
    out
}

/// `[gaze]`, commented out with a note on what is missing unless every part is there.
fn draft_gaze(draft: &Draft) -> String {
    let has_camera = |name: &str| draft.cameras.iter().any(|c| c.side.name == name);
    let fields = [
        ("neck_yaw", &draft.neck_yaw, "no joint named like neck_yaw"),
        ("neck_pitch", &draft.neck_pitch, "no joint named like neck_pitch"),
        ("left_eye_pan", &draft.left_eye_pan, "no left eye-pan joint (l_eye_pan, l_eye_pan_joint)"),
        ("right_eye_pan", &draft.right_eye_pan, "no right eye-pan joint (r_eye_pan, r_eye_pan_joint)"),
    ];
    let complete = fields.iter().all(|(_, v, _)| v.is_some()) && has_camera("left") && has_camera("right");
    let prefix = if complete { "" } else { "# " };
    let mut out = String::from("\n");
    if !complete {
        out += "# TODO: [gaze] is commented out: the URDF lacks the parts below. A profile may attach the eyes \
                (tilt and pans) with [[attach]]: see meshes/profiles/icub-models-iCubGenova04.toml.\n";
    }
    out += &format!("{prefix}[gaze]\n");
    for (key, value, missing) in fields {
        match value {
            Some(joint) => out += &format!("{prefix}{key} = {}\n", quoted(joint)),
            None => out += &format!("# {key} = \"\"  # TODO: {missing}\n"),
        }
    }
    // Optional: the learned reaching's head tracker tilts the eyes with it.
    if let Some(tilt) = &draft.eyes_tilt {
        out += &format!("{prefix}eyes_tilt = {}\n", quoted(tilt));
    }
    for name in ["left", "right"].into_iter().filter(|n| !has_camera(n)) {
        out += &format!("# TODO: no {name} camera for the gaze's {name}_camera (see [[cameras]])\n");
    }
    if draft.neck_yaw.is_some() && draft.neck_pitch.is_some() {
        out += &format!("{prefix}port = \"head\"\n");
    }
    out += "# TODO: [gaze.box.<arm>]: each arm's gaze box for the reachability map, degrees [low, high]:\n\
            #   yaw_deg, pitch_deg, vergence_deg (see meshes/icub-like/profile.toml)\n";
    out
}

fn draft_arm(draft: &Draft, arm: &FoundArm) -> String {
    let mut out = String::from("\n[[arms]]\n");
    out += &format!("name = {}\n", quoted(arm.side.name));
    out += &format!("# guess: the moving joints of the {} side from {} to the hand\n", arm.side.name, draft.base);
    out += &format!("joints = {}\n", string_list(&arm.joints));
    if arm.hand_guessed {
        out += "# guess: the link of this side named like a hand, gripper or wrist\n";
    }
    out += &format!("hand = {}\n", quoted(&arm.hand));
    if arm.fingertips.is_empty() {
        out += "# TODO: fingertips: no link named like a tip below the hand (overlays and `evaluate` then \
                report the hand alone; `servo-sim` needs two)\n";
    } else {
        out += &format!("fingertips = {}\n", string_list(&arm.fingertips));
    }
    if arm.render_guessed {
        out += "# guess: the child link of the arm's second joint (no upper_arm link)\n";
    }
    out += &format!("render_from = {}\n", string_list(&[&arm.render_from]));
    out += &format!("port = {}\n", quoted(&format!("{}_arm", arm.side.name)));
    out += "# rest_deg is omitted: the joints' range centres.\n";
    out += &draft_simulation(draft, arm);
    out
}

/// The `[arms.simulation]` an arm needs for `simulate` and for `profile check` to see the
/// hand at a reference pose, commented out: its pose cannot be guessed from the URDF.
fn draft_simulation(draft: &Draft, arm: &FoundArm) -> String {
    let mut pose = Vec::new();
    if draft.neck_yaw.is_some() && draft.neck_pitch.is_some() {
        pose.push(format!("head = {}", zeros(6)));
    }
    pose.push(format!("{}_arm = {}", arm.side.name, zeros(arm.joints.len())));
    format!(
        "# TODO: [arms.simulation]: the reach pose (port values in degrees, with the hand in view of the cameras;\n\
         #   `profile check` checks the hand's view there, else at home positions) and the babbling per joint:\n\
         # [arms.simulation]\n\
         # pose_deg = {{ {} }}\n\
         # babble_deg = {}\n",
        pose.join(", "),
        zeros(arm.joints.len())
    )
}

fn draft_cameras(draft: &Draft) -> String {
    let mut out = String::new();
    if draft.cameras.is_empty() {
        out += "\n# TODO: [[cameras]]: no link named like a camera or an eye. Add cameras on the head's links, or \
                attach eye links with [[attach]] (see meshes/profiles/icub-models-iCubGenova04.toml).\n";
    }
    let k = GUESSED_INTRINSICS;
    for camera in &draft.cameras {
        out += "\n[[cameras]]\n";
        out += &format!("name = {}\n", quoted(camera.side.name));
        match camera.source {
            CameraSource::CameraLink => {}
            CameraSource::EyeLink => out += "# guess: the camera sits at the eye link (no camera link)\n",
            CameraSource::EyePan => out += "# guess: the camera sits at the eye-pan joint's child link\n",
        }
        out += "# guess: the link's axes are OpenCV's (x right, y down, z forward); else set xyz and rpy_deg\n";
        out += &format!("link = {}\n", quoted(&camera.link));
        out += "# guess: iCub's eyes at 320x240; set the calibrated size, focal lengths and principal point\n";
        out += &format!(
            "width = {}\nheight = {}\nfx = {:?}\nfy = {:?}\ncx = {:?}\ncy = {:?}\n",
            k.width, k.height, k.fx, k.fy, k.cx, k.cy
        );
    }
    out
}

fn draft_ports(draft: &Draft) -> String {
    let mut out = draft_head_port(draft);
    let torso_order = [&draft.torso[0], &draft.torso[2], &draft.torso[1]];
    if torso_order.iter().any(|j| j.is_some()) {
        let values: Vec<&str> = torso_order.iter().map(|j| j.as_deref().unwrap_or("_")).collect();
        out += "\n# guess: iCub's torso port (yaw, roll, pitch); `_` ignores a value\n";
        out += &format!("[[ports]]\nname = \"torso\"\nvalues = {}\n", string_list(&values));
    }
    for arm in &draft.arms {
        out += "\n# guess: the arm joints in chain order. iCub's arm ports also report 9 hand values after the 7 arm\n\
                #   joints: append their names (with [[couplings]] to the finger joints) or \"_\" for each.\n";
        out += &format!("[[ports]]\nname = \"{}_arm\"\nvalues = {}\n", arm.side.name, string_list(&arm.joints));
    }
    out
}

/// iCub's head port, with the eye pans coupled to version and vergence when there are eyes.
fn draft_head_port(draft: &Draft) -> String {
    let (Some(pitch), Some(yaw)) = (&draft.neck_pitch, &draft.neck_yaw) else {
        return "\n# TODO: [[ports]] head: no neck_pitch and neck_yaw joints for iCub's head port\n".into();
    };
    let eyes = draft.left_eye_pan.as_ref().zip(draft.right_eye_pan.as_ref());
    let values = [
        pitch.as_str(),
        draft.neck_roll.as_deref().unwrap_or(IGNORED_VALUE),
        yaw.as_str(),
        draft.eyes_tilt.as_deref().unwrap_or(IGNORED_VALUE),
        if eyes.is_some() { "eyes_version" } else { IGNORED_VALUE },
        if eyes.is_some() { "eyes_vergence" } else { IGNORED_VALUE },
    ];
    let mut out = String::from(
        "\n# guess: iCub's head port (neck pitch, roll, yaw, eyes tilt, version, vergence); `_` ignores a value\n",
    );
    if values.contains(&IGNORED_VALUE) {
        out += "# TODO: name the values marked `_` once the URDF (or [[attach]]) has those joints\n";
    }
    out += &format!("[[ports]]\nname = \"head\"\nvalues = {}\n", string_list(&values));
    if let Some((left, right)) = eyes {
        out += "\n# guess: iCub's eye coupling: pan = version ± vergence / 2\n";
        for (joint, sign) in [(left, "0.5"), (right, "-0.5")] {
            out += &format!(
                "[[couplings]]\njoint = {}\nterms = {{ eyes_version = 1.0, eyes_vergence = {sign} }}\n\n",
                quoted(joint)
            );
        }
        out.pop();
    }
    out
}
