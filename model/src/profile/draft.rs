//! `bodyschema profile init`'s guesses: where a URDF's base, cameras, arms, hands,
//! fingertips, gaze and torso joints are, by the iCub ecosystem's and ROS's usual names
//! (`r_hand`, `neck_yaw`, `root_link`, ...). A draft marks every guess; the user reviews it,
//! and everything else reads the names from the profile.

use std::path::{Path, PathBuf};

use crate::{Chain, Robot};

/// iCub's eyes at 320×240: the intrinsics a draft guesses for every camera.
pub const GUESSED_INTRINSICS: crate::Intrinsics = crate::Intrinsics::ICUB_320X240;

/// Words that mark a finger's joint or link.
pub const FINGER_WORDS: [&str; 7] = ["thumb", "index", "middle", "ring", "little", "pinky", "finger"];

/// The fingertips a draft lists first, in this order.
pub const FINGERTIP_ORDER: [&str; 3] = ["thumb", "index", "middle"];

/// One side of a humanoid, as URDF names mark it.
#[derive(Debug, Clone, Copy)]
pub struct Side {
    /// The arm's and the camera's name in the profile.
    pub name: &'static str,
    /// The prefixes of this side's links and joints, iCub's first.
    pub prefixes: [&'static str; 2],
}

/// The two sides, right first.
pub const SIDES: [Side; 2] =
    [Side { name: "right", prefixes: ["r_", "right_"] }, Side { name: "left", prefixes: ["l_", "left_"] }];

impl Side {
    /// Whether a name starts with one of this side's prefixes.
    pub fn prefixes(self, name: &str) -> bool {
        self.prefixes.iter().any(|p| name.starts_with(p))
    }

    /// Whether a name says this side anywhere ("l_eye", "camera_left").
    pub fn marks(self, name: &str) -> bool {
        self.prefixes(name) || name.to_lowercase().contains(self.name)
    }
}

/// Where a drafted camera's link came from.
#[derive(Debug, Clone, Copy)]
pub enum CameraSource {
    /// A link named like a camera.
    CameraLink,
    /// A link named like an eye.
    EyeLink,
    /// The child link of the side's eye-pan joint.
    EyePan,
}

/// A camera the draft places.
#[derive(Debug)]
pub struct FoundCamera {
    /// The eye it is.
    pub side: Side,
    /// The link it is fixed to.
    pub link: String,
    /// How the link was found.
    pub source: CameraSource,
}

/// An arm the draft describes.
#[derive(Debug)]
pub struct FoundArm {
    /// The arm's side.
    pub side: Side,
    /// The hand link.
    pub hand: String,
    /// The hand is not `{prefix}hand` but a link named like a hand, gripper or wrist.
    pub hand_guessed: bool,
    /// The arm's joints, shoulder to wrist.
    pub joints: Vec<String>,
    /// The first link rendered for scoring.
    pub render_from: String,
    /// `render_from` is the child of the arm's second joint, not `{prefix}upper_arm`.
    pub render_guessed: bool,
    /// The fingertip links.
    pub fingertips: Vec<String>,
}

/// What `profile init` found in a URDF.
#[derive(Debug)]
pub struct Draft {
    /// The URDF's robot name.
    pub robot_name: String,
    /// The URDF the draft is of.
    pub urdf: PathBuf,
    /// The base link.
    pub base: String,
    /// The base is the URDF's root link, neither "root_link" nor "base_link".
    pub base_guessed: bool,
    /// The cameras found.
    pub cameras: Vec<FoundCamera>,
    /// The arms found.
    pub arms: Vec<FoundArm>,
    /// The sides without a hand link.
    pub sides_without_arm: Vec<&'static str>,
    /// The neck yaw joint, when found.
    pub neck_yaw: Option<String>,
    /// The neck pitch joint, when found.
    pub neck_pitch: Option<String>,
    /// The neck roll joint, when found.
    pub neck_roll: Option<String>,
    /// The eyes tilt joint, when found.
    pub eyes_tilt: Option<String>,
    /// The left eye pan joint, when found.
    pub left_eye_pan: Option<String>,
    /// The right eye pan joint, when found.
    pub right_eye_pan: Option<String>,
    /// torso_yaw, torso_pitch, torso_roll where present.
    pub torso: [Option<String>; 3],
}

/// Everything `profile init` can find in a URDF by the usual names.
pub fn find_draft(robot: &Robot, urdf: &Path) -> Draft {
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
pub fn find_base(robot: &Robot) -> (String, bool) {
    for name in ["root_link", "base_link"] {
        if robot.link_index(name).is_ok() {
            return (name.to_owned(), false);
        }
    }
    (robot.links()[robot.root_link()].name.clone(), true)
}

/// A side's camera: a link named like a camera (an optical frame first), else one named
/// like an eye, else the child of the side's eye-pan joint.
pub fn find_camera(robot: &Robot, side: Side, eye_pan: &Option<String>) -> Option<FoundCamera> {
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
pub fn depth(robot: &Robot, link: usize) -> usize {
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
pub fn find_hand(robot: &Robot, side: Side) -> Option<(String, bool)> {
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

/// The arm of `side` from `base` to its hand, with its fingertips.
pub fn find_arm(robot: &Robot, base: &str, side: Side) -> Option<FoundArm> {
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
pub fn find_fingertips(robot: &Robot, hand: &str) -> Vec<String> {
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
