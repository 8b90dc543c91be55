//! `bodyschema profile init` and `bodyschema profile check`: draft a robot profile from a
//! URDF by iCub's and ROS's usual names, and check a profile against its robot.
//!
//! `init` writes what it finds and marks every guess (`# guess: ...`) and every key it could
//! not fill (`# TODO: ...`). `check` prints each problem on its own line as `KEY: problem`,
//! gathering as many as it can, and fails when there is one.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use bodyschema_calib::control::gaze::GazeModel;
use bodyschema_model::{
    ArmProfile, Camera, Chain, LoadOptions, ModelError, PackagePath, ProfileSpec, Robot, RobotProfile,
};
use nalgebra::Point3;

#[derive(Debug, clap::Subcommand)]
pub enum ProfileCommand {
    /// Draft a profile from a URDF: base, cameras, arms, gaze, torso and iCub's ports
    Init(InitArgs),
    /// Check a profile against its URDF; prints each problem as `KEY: problem`
    Check(CheckArgs),
}

#[derive(Debug, clap::Args)]
pub struct InitArgs {
    /// The robot's URDF (kinematics only: meshes are not needed)
    #[arg(value_name = "URDF")]
    urdf: PathBuf,
    /// Write the draft here [default: stdout]
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
    /// Folders holding ROS packages, `:`-separated (as for the other commands)
    #[arg(long, value_name = "DIR[:DIR...]")]
    package_path: Vec<String>,
}

#[derive(Debug, clap::Args)]
pub struct CheckArgs {
    /// The robot's URDF (kinematics only: meshes are not needed)
    #[arg(value_name = "URDF")]
    urdf: PathBuf,
    /// The profile to check
    #[arg(long, value_name = "FILE")]
    profile: PathBuf,
    /// Folders holding ROS packages, `:`-separated (as for the other commands)
    #[arg(long, value_name = "DIR[:DIR...]")]
    package_path: Vec<String>,
}

pub(super) fn run(command: ProfileCommand) -> Result<()> {
    match command {
        ProfileCommand::Init(args) => init(args),
        ProfileCommand::Check(args) => check(args),
    }
}

/// The robot's kinematics with a profile's `[[attach]]` links and joints, without meshes.
fn load_kinematics(
    urdf: &Path,
    package_path: &[String],
    attachments: Vec<bodyschema_model::AttachSpec>,
) -> Result<Robot, ModelError> {
    let dirs: Vec<PathBuf> = package_path.iter().flat_map(|list| PackagePath::parse_list(list)).collect();
    let options = LoadOptions { package_path: PackagePath::from_cli_and_env(&dirs), meshes: false, attachments };
    Robot::load(urdf, &options)
}

// ---------------------------------------------------------------------------------------
// profile init
// ---------------------------------------------------------------------------------------

/// iCub's eyes at 320×240: the intrinsics a draft guesses for every camera.
const GUESSED_INTRINSICS: bodyschema_model::Intrinsics = bodyschema_model::Intrinsics::ICUB_320X240;

/// Words that mark a finger's joint or link.
const FINGER_WORDS: [&str; 7] = ["thumb", "index", "middle", "ring", "little", "pinky", "finger"];

/// The fingertips a draft lists first, in this order.
const FINGERTIP_ORDER: [&str; 3] = ["thumb", "index", "middle"];

/// One side of a humanoid, as URDF names mark it.
#[derive(Debug, Clone, Copy)]
struct Side {
    /// The arm's and the camera's name in the profile.
    name: &'static str,
    /// The prefixes of this side's links and joints, iCub's first.
    prefixes: [&'static str; 2],
}

const SIDES: [Side; 2] =
    [Side { name: "right", prefixes: ["r_", "right_"] }, Side { name: "left", prefixes: ["l_", "left_"] }];

impl Side {
    /// Whether a name starts with one of this side's prefixes.
    fn prefixes(self, name: &str) -> bool {
        self.prefixes.iter().any(|p| name.starts_with(p))
    }

    /// Whether a name says this side anywhere ("l_eye", "camera_left").
    fn marks(self, name: &str) -> bool {
        self.prefixes(name) || name.to_lowercase().contains(self.name)
    }
}

/// Where a drafted camera's link came from.
#[derive(Debug, Clone, Copy)]
enum CameraSource {
    /// A link named like a camera.
    CameraLink,
    /// A link named like an eye.
    EyeLink,
    /// The child link of the side's eye-pan joint.
    EyePan,
}

/// A camera the draft places.
#[derive(Debug)]
struct FoundCamera {
    side: Side,
    link: String,
    source: CameraSource,
}

/// An arm the draft describes.
#[derive(Debug)]
struct FoundArm {
    side: Side,
    hand: String,
    /// The hand is not `{prefix}hand` but a link named like a hand, gripper or wrist.
    hand_guessed: bool,
    joints: Vec<String>,
    render_from: String,
    /// `render_from` is the child of the arm's second joint, not `{prefix}upper_arm`.
    render_guessed: bool,
    fingertips: Vec<String>,
}

/// What `profile init` found in a URDF.
#[derive(Debug)]
struct Draft {
    robot_name: String,
    urdf: PathBuf,
    base: String,
    /// The base is the URDF's root link, neither "root_link" nor "base_link".
    base_guessed: bool,
    cameras: Vec<FoundCamera>,
    arms: Vec<FoundArm>,
    /// The sides without a hand link.
    sides_without_arm: Vec<&'static str>,
    neck_yaw: Option<String>,
    neck_pitch: Option<String>,
    neck_roll: Option<String>,
    eyes_tilt: Option<String>,
    left_eye_pan: Option<String>,
    right_eye_pan: Option<String>,
    /// torso_yaw, torso_pitch, torso_roll where present.
    torso: [Option<String>; 3],
}

fn init(args: InitArgs) -> Result<()> {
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

fn find_draft(robot: &Robot, urdf: &Path) -> Draft {
    let (base, base_guessed) = find_base(robot);
    let joint = |part: &str| robot.variable_names().find(|n| n.contains(part)).map(str::to_owned);
    let eye_pan = |side: Side| {
        robot.variable_names().find(|n| side.prefixes(n) && n.contains("eye") && n.contains("pan")).map(str::to_owned)
    };
    let [right, left] = SIDES;
    let (right_eye_pan, left_eye_pan) = (eye_pan(right), eye_pan(left));
    // Cameras left then right, as iCub's profiles list them.
    let cameras = [(left, &left_eye_pan), (right, &right_eye_pan)]
        .into_iter()
        .filter_map(|(side, eye_pan)| find_camera(robot, side, eye_pan))
        .collect();
    let mut arms = Vec::new();
    let mut sides_without_arm = Vec::new();
    for side in SIDES {
        match find_arm(robot, &base, side) {
            Some(arm) => arms.push(arm),
            None => sides_without_arm.push(side.name),
        }
    }
    let exact = |name: &str| robot.variable_index(name).is_ok().then(|| name.to_owned());
    Draft {
        robot_name: robot.name().to_owned(),
        urdf: urdf.to_owned(),
        base,
        base_guessed,
        cameras,
        arms,
        sides_without_arm,
        neck_yaw: joint("neck_yaw"),
        neck_pitch: joint("neck_pitch"),
        neck_roll: joint("neck_roll"),
        eyes_tilt: joint("eyes_tilt").or_else(|| joint("eye_tilt")),
        left_eye_pan,
        right_eye_pan,
        torso: [exact("torso_yaw"), exact("torso_pitch"), exact("torso_roll")],
    }
}

/// "root_link", else "base_link", else the URDF's root link (a guess).
fn find_base(robot: &Robot) -> (String, bool) {
    for name in ["root_link", "base_link"] {
        if robot.link_index(name).is_ok() {
            return (name.to_owned(), false);
        }
    }
    (robot.links()[robot.root_link()].name.clone(), true)
}

/// A side's camera: a link named like a camera (an optical frame first), else one named
/// like an eye, else the child of the side's eye-pan joint.
fn find_camera(robot: &Robot, side: Side, eye_pan: &Option<String>) -> Option<FoundCamera> {
    let names = || robot.links().iter().map(|l| l.name.as_str());
    let cameras: Vec<&str> = names().filter(|n| n.to_lowercase().contains("camera") && side.marks(n)).collect();
    let camera = cameras.iter().find(|n| n.contains("optical")).or(cameras.first());
    if let Some(link) = camera {
        return Some(FoundCamera { side, link: (*link).to_owned(), source: CameraSource::CameraLink });
    }
    let exact_eye = side.prefixes.iter().map(|p| format!("{p}eye")).find(|n| robot.link_index(n).is_ok());
    let eye = exact_eye.or_else(|| {
        names()
            .filter(|n| n.to_lowercase().contains("eye") && !n.contains("lid") && side.marks(n))
            .min_by_key(|n| n.len())
            .map(str::to_owned)
    });
    if let Some(link) = eye {
        return Some(FoundCamera { side, link, source: CameraSource::EyeLink });
    }
    let pan = robot.joints().iter().find(|j| Some(&j.name) == eye_pan.as_ref())?;
    Some(FoundCamera { side, link: robot.links()[pan.child_link].name.clone(), source: CameraSource::EyePan })
}

/// Number of joints between a link and the root.
fn depth(robot: &Robot, link: usize) -> usize {
    let mut depth = 0;
    let mut current = link;
    while let Some(joint) = robot.links()[current].parent_joint {
        current = robot.joints()[joint].parent_link;
        depth += 1;
        if depth > robot.links().len() {
            break;
        }
    }
    depth
}

/// A side's hand: `{prefix}hand`, else the link of that side named like a hand or gripper
/// nearest the root, else the one named like a wrist farthest from it (a guess).
fn find_hand(robot: &Robot, side: Side) -> Option<(String, bool)> {
    if let Some(hand) = side.prefixes.iter().map(|p| format!("{p}hand")).find(|n| robot.link_index(n).is_ok()) {
        return Some((hand, false));
    }
    let of_side = |word: &str| -> Vec<(usize, usize)> {
        let links = robot.links().iter().enumerate();
        links
            .filter(|(_, l)| side.prefixes(&l.name) && l.name.contains(word))
            .map(|(i, _)| (depth(robot, i), i))
            .collect()
    };
    let nearest = ["hand", "gripper"].iter().find_map(|w| of_side(w).into_iter().min());
    let link = nearest.or_else(|| of_side("wrist").into_iter().max()).map(|(_, i)| i)?;
    Some((robot.links()[link].name.clone(), true))
}

fn find_arm(robot: &Robot, base: &str, side: Side) -> Option<FoundArm> {
    let (hand, hand_guessed) = find_hand(robot, side)?;
    let chain = Chain::new(robot, base, &hand).ok()?;
    let joints: Vec<String> = chain
        .variables()
        .map(|v| robot.variable_joint(v).name.clone())
        .filter(|name| side.prefixes(name) && !FINGER_WORDS.iter().any(|w| name.contains(w)))
        .collect();
    if joints.is_empty() {
        return None;
    }
    let upper_arm = side.prefixes.iter().map(|p| format!("{p}upper_arm")).find(|n| robot.link_index(n).is_ok());
    let (render_from, render_guessed) = match upper_arm {
        Some(link) => (link, false),
        None => {
            let second = joints.get(1).or(joints.first())?;
            let joint = robot.joints().iter().find(|j| &j.name == second)?;
            (robot.links()[joint.child_link].name.clone(), true)
        }
    };
    let fingertips = find_fingertips(robot, &hand);
    Some(FoundArm { side, hand, hand_guessed, joints, render_from, render_guessed, fingertips })
}

/// The links below the hand named like tips: thumb, index, middle, then others; three at most.
fn find_fingertips(robot: &Robot, hand: &str) -> Vec<String> {
    let Ok(hand) = robot.link_index(hand) else { return Vec::new() };
    let mut tips: Vec<&str> = robot
        .subtree_links(hand)
        .into_iter()
        .map(|l| robot.links()[l].name.as_str())
        .filter(|n| n.contains("tip"))
        .collect();
    tips.sort_by_key(|n| FINGERTIP_ORDER.iter().position(|f| n.contains(f)).unwrap_or(FINGERTIP_ORDER.len()));
    tips.into_iter().take(3).map(str::to_owned).collect()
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
        draft.neck_roll.as_deref().unwrap_or(IGNORED),
        yaw.as_str(),
        draft.eyes_tilt.as_deref().unwrap_or(IGNORED),
        if eyes.is_some() { "eyes_version" } else { IGNORED },
        if eyes.is_some() { "eyes_vergence" } else { IGNORED },
    ];
    let mut out = String::from(
        "\n# guess: iCub's head port (neck pitch, roll, yaw, eyes tilt, version, vergence); `_` ignores a value\n",
    );
    if values.contains(&IGNORED) {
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

// ---------------------------------------------------------------------------------------
// profile check
// ---------------------------------------------------------------------------------------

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

fn check(args: CheckArgs) -> Result<()> {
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
    let robot = match load_checked_robot(&args, &spec) {
        Ok(robot) => robot,
        Err((key, error)) => {
            report.problem(&key, error);
            return report.finish(&args.profile);
        }
    };
    check_names(&spec, &robot, &mut report);
    check_ports(&spec, &robot, &mut report);
    check_boxes_and_torso(&spec, &mut report);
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
        print!("{}", summary(&robot, &profile, &args.profile));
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

/// The URDF with the profile's `[[attach]]`; on failure the key at fault and the error.
fn load_checked_robot(args: &CheckArgs, spec: &ProfileSpec) -> Result<Robot, (String, ModelError)> {
    load_kinematics(&args.urdf, &args.package_path, spec.attach.clone()).map_err(|error| {
        if let ModelError::Invalid { key, message } = error {
            return (key.clone(), ModelError::Invalid { key, message });
        }
        let urdf_alone_loads = load_kinematics(&args.urdf, &args.package_path, Vec::new()).is_ok();
        let key = if !spec.attach.is_empty() && urdf_alone_loads { "attach" } else { "urdf" };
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

/// The value name that ignores a slot of a port.
const IGNORED: &str = "_";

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
            if value != IGNORED && slots.iter().any(|(v, _, _)| v == value) {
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
            match slots.iter().find(|(v, _, _)| v == value && value != IGNORED) {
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
            if value == IGNORED || coupled.contains(&value.as_str()) {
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
fn summary(robot: &Robot, profile: &RobotProfile, path: &Path) -> String {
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
        .map(|c| format!("{} on {} {}x{}", c.name, robot.links()[c.link].name, c.intrinsics.width, c.intrinsics.height))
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
    out
}
