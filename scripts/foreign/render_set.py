#!/usr/bin/env python3
"""Re-renders a recorded set with PyBullet's TinyRenderer, so that its pixels are not ours.

Input: a set written by `bodyschema simulate` (its encoder values, its frames' order and its
ground_truth.json). Output: a set of the same format whose images PyBullet draws: its own
URDF loader and forward kinematics put the arm and the cameras where the true joint values
(measured + offset, DESIGN.md's sign) place them, and TinyRenderer (a CPU rasteriser that
shares no code with bodyschema's wgpu renderer) shades them in a scene of the chosen image
configuration. The truth goes to a file outside the set (--truth), so a calibration run on
the set cannot read it.

Image configurations (every random choice is drawn from --seed):
  shaded      another shading: a light from a random direction, random greys on the robot,
              a plain wall and a table, sensor noise
  cluttered   shaded + stripes, railings and cables behind the arm (thin, high contrast),
              a checked table, blur, noise and JPEG compression
  occluded    cluttered + the fingers up to 15 degrees from where the hand encoders say and
              a box in front of the forearm in a third of the frames
  camera      cluttered + intrinsics off by up to 2 % and each camera's frame rotated by up
              to 1.5 degrees about each axis (an arm-only calibration cannot remove this: it
              measures what camera errors cost, see docs/RESULTS.md)
"""

import argparse
import contextlib
import io
import json
import math
import os
import shutil
import sys
import tempfile
import tomllib
import xml.etree.ElementTree as ET

import numpy as np
import pybullet as pb
from PIL import Image, ImageFilter

CONFIGURATIONS = ("shaded", "cluttered", "occluded", "camera")


@contextlib.contextmanager
def c_output_silenced():
    """PyBullet's C++ loader writes a warning per link without inertia to the process's
    stdout, mid-line; keep that out of the JSON this prints."""
    sys.stdout.flush()
    saved = os.dup(1)
    with open(os.devnull, "w") as null:
        os.dup2(null.fileno(), 1)
        try:
            yield
        finally:
            os.dup2(saved, 1)
            os.close(saved)


def rotation_rpy(roll, pitch, yaw):
    """URDF's fixed-axis roll, pitch, yaw (radians) as a 3x3 matrix: Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr, cp, sp, cy, sy = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch), math.cos(yaw), math.sin(yaw)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def write_upper_body(urdf, camera_links, arm_links, package_path, out):
    """A copy of `urdf` with the visuals of the upper body only: the subtree of the arms'
    first common ancestor (the chest), less the head that carries the cameras (the parent of
    the cameras' first common ancestor, and all below it); its mesh paths made absolute
    (`package://PACKAGE/...` found in the `package_path` folders). A real eye camera does not
    see its own head, and the legs are out of view; TinyRenderer does not clip, and a
    triangle that reaches behind the camera close to its plane takes minutes to fill."""
    tree = ET.parse(urdf)
    root = tree.getroot()
    parent_of = {j.find("child").get("link"): j.find("parent").get("link") for j in root.findall("joint")}
    children = {}
    for child, parent in parent_of.items():
        children.setdefault(parent, []).append(child)

    def ancestors(link):
        chain = [link]
        while chain[-1] in parent_of:
            chain.append(parent_of[chain[-1]])
        return chain

    def common_ancestor(links):
        chains = [ancestors(link) for link in links]
        return next(link for link in chains[0] if all(link in c for c in chains))

    def subtree(top):
        found, stack = set(), [top]
        while stack:
            link = stack.pop()
            found.add(link)
            stack.extend(children.get(link, []))
        return found

    shown = subtree(common_ancestor(arm_links)) if arm_links else {l.get("name") for l in root.findall("link")}
    if camera_links:
        top = common_ancestor(camera_links)
        shown -= subtree(parent_of.get(top, top))
    folder = os.path.dirname(os.path.abspath(urdf))
    for link in root.findall("link"):
        if link.get("name") not in shown:
            # PyBullet draws a link without a visual by its collision shape: both go.
            for element in link.findall("visual") + link.findall("collision"):
                link.remove(element)
        for mesh in link.iter("mesh"):
            name = mesh.get("filename", "")
            if name.startswith("package://"):
                relative = name[len("package://"):]
                found = [os.path.join(p, relative) for p in package_path if os.path.exists(os.path.join(p, relative))]
                if not found:
                    sys.exit(f"render_set: {name} (link {link.get('name')}) is in none of the package folders {package_path}")
                mesh.set("filename", os.path.abspath(found[0]))
            elif not os.path.isabs(name):
                mesh.set("filename", os.path.join(folder, name))
    tree.write(out)


def pose_matrix(position, quaternion):
    m = np.eye(4)
    m[:3, :3] = np.array(pb.getMatrixFromQuaternion(quaternion)).reshape(3, 3)
    m[:3, 3] = position
    return m


class Robot:
    """The URDF as PyBullet loads it, driven by the profile's ports and couplings."""

    def __init__(self, urdf, package_path, profile):
        cameras = [c["link"] for c in profile.get("cameras", [])]
        arms = [a["render_from"][0] for a in profile.get("arms", []) if a.get("render_from")]
        with tempfile.TemporaryDirectory() as folder:
            upper_body = os.path.join(folder, "robot.urdf")
            write_upper_body(urdf, cameras, arms, package_path, upper_body)
            with c_output_silenced():
                self.body = pb.loadURDF(upper_body, useFixedBase=True, flags=pb.URDF_USE_MATERIAL_COLORS_FROM_MTL)
        self.joint_index, self.link_index = {}, {}
        root = pb.getBodyInfo(self.body)[0].decode()
        self.link_index[root] = -1
        for j in range(pb.getNumJoints(self.body)):
            info = pb.getJointInfo(self.body, j)
            self.link_index[info[12].decode()] = j
            if info[2] in (pb.JOINT_REVOLUTE, pb.JOINT_PRISMATIC):
                self.joint_index[info[1].decode()] = j
        self.ports = {p["name"]: p["values"] for p in profile.get("ports", [])}
        self.couplings = {c["joint"]: c["terms"] for c in profile.get("couplings", [])}

    def joint_values_deg(self, encoders):
        """Joint values (degrees) from port values: couplings first, else a value named like
        an uncoupled joint drives it 1:1 (the profile's rule)."""
        values = {}
        for port, numbers in encoders.items():
            for name, v in zip(self.ports.get(port, []), numbers):
                values[name] = v
        joints = {}
        for name in self.joint_index:
            if name in self.couplings:
                joints[name] = sum(gain * values.get(term, 0.0) for term, gain in self.couplings[name].items())
            elif name in values:
                joints[name] = values[name]
        return joints

    def set_joints_deg(self, joints):
        for name, deg in joints.items():
            if name in self.joint_index:
                pb.resetJointState(self.body, self.joint_index[name], math.radians(deg))

    def link_pose(self, link):
        """The link's URDF frame in the world, 4x4."""
        index = self.link_index[link]
        if index == -1:
            position, orientation = pb.getBasePositionAndOrientation(self.body)
            # The base's inertial frame is what PyBullet reports; undo it for the link frame.
            inertial = pb.getDynamicsInfo(self.body, -1)
            world_inertial = pose_matrix(position, orientation)
            local = pose_matrix(inertial[3], inertial[4])
            return world_inertial @ np.linalg.inv(local)
        state = pb.getLinkState(self.body, index, computeForwardKinematics=True)
        return pose_matrix(state[4], state[5])

    def links(self):
        return list(self.link_index.values())


def opengl_projection(fx, fy, cx, cy, width, height, near=0.02, far=20.0):
    """bodyschema's pinhole (u = fx x/z + cx, pixel origin at the top-left corner) as an
    OpenGL projection of a camera looking down -z with y up, column-major for PyBullet."""
    p = np.array([
        [2 * fx / width, 0, 1 - 2 * cx / width, 0],
        [0, 2 * fy / height, 2 * cy / height - 1, 0],
        [0, 0, -(far + near) / (far - near), -2 * far * near / (far - near)],
        [0, 0, -1, 0],
    ])
    return p.T.flatten().tolist()


def opengl_view(world_from_camera):
    """The view matrix of a camera with OpenCV axes (x right, y down, z forward)."""
    gl_from_cv = np.diag([1.0, -1.0, -1.0, 1.0])
    view = gl_from_cv @ np.linalg.inv(world_from_camera)
    return view.T.flatten().tolist()


def box(half_extents, position, rotation, rgba):
    shape = pb.createVisualShape(pb.GEOM_BOX, halfExtents=half_extents, rgbaColor=rgba)
    q = quaternion_from_matrix(rotation)
    return pb.createMultiBody(baseMass=0, baseVisualShapeIndex=shape, basePosition=position.tolist(), baseOrientation=q)


def quaternion_from_matrix(r):
    """x, y, z, w of a rotation matrix (Shepperd's method)."""
    trace = r[0, 0] + r[1, 1] + r[2, 2]
    if trace > 0:
        s = 2 * math.sqrt(trace + 1)
        return [(r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s, s / 4]
    i = int(np.argmax([r[0, 0], r[1, 1], r[2, 2]]))
    j, k = (i + 1) % 3, (i + 2) % 3
    s = 2 * math.sqrt(1 + r[i, i] - r[j, j] - r[k, k])
    q = [0.0, 0.0, 0.0, 0.0]
    q[i] = s / 4
    q[j] = (r[j, i] + r[i, j]) / s
    q[k] = (r[k, i] + r[i, k]) / s
    q[3] = (r[k, j] - r[j, k]) / s
    return q


def frame_axes(normal, up):
    """A rotation whose z is `normal` and whose y is as close to `up` as it can be."""
    z = normal / np.linalg.norm(normal)
    x = np.cross(up, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return np.column_stack([x, y, z])


class Scene:
    """The world behind and around the arm, placed from where the eyes and the hand are over
    the whole set, so that nothing of it stands between a camera and the arm (except the
    occluder of the `occluded` configuration, on purpose)."""

    def __init__(self, rng, configuration, eye, hands, arm_points, up):
        self.rng = rng
        hand_mean = hands.mean(axis=0)
        view = hand_mean - eye
        reach = np.linalg.norm(view)
        view /= reach
        # Behind: the farthest hand along the view plus a margin.
        depth = max(float(np.max((hands - eye) @ view)), reach)
        wall_distance = depth + rng.uniform(0.5, 1.0)
        rotation = frame_axes(-view, up)
        grey = rng.uniform(0.25, 0.85)
        tint = np.clip(grey + rng.uniform(-0.1, 0.1, 3), 0, 1)
        box([2.5, 2.5, 0.01], eye + view * wall_distance, rotation, [*tint, 1])
        # The table: below the lowest hand or elbow, level with the world's floor direction.
        lowest = float(np.min((arm_points - eye) @ up))
        table_centre = eye + view * (reach + 0.1) + up * (lowest - rng.uniform(0.08, 0.15))
        table_rotation = frame_axes(up, -view)
        table_grey = rng.uniform(0.2, 0.8)
        box([0.8, 0.8, 0.01], table_centre, table_rotation, [table_grey, table_grey * 0.9, table_grey * 0.8, 1])
        if configuration == "shaded":
            return
        x_axis, y_axis = rotation[:, 0], rotation[:, 1]
        contrast = [0.05, 0.05, 0.05, 1] if grey > 0.5 else [0.95, 0.95, 0.9, 1]
        # Stripes on the wall.
        stripes = rng.integers(4, 10)
        spacing = rng.uniform(0.08, 0.2)
        for i in range(stripes):
            offset = (i - stripes / 2) * spacing
            box([rng.uniform(0.002, 0.008), 2.0, 0.012], eye + view * (wall_distance - 0.02) + x_axis * offset, rotation, contrast)
        # Railings: horizontal bars and a few posts between the hand and the wall.
        rail_distance = depth + rng.uniform(0.2, 0.4)
        for i in range(rng.integers(3, 7)):
            height = rng.uniform(-0.4, 0.4)
            box([2.0, rng.uniform(0.003, 0.008), 0.005], eye + view * rail_distance + y_axis * height, rotation, contrast)
        for i in range(rng.integers(2, 5)):
            side = rng.uniform(-0.5, 0.5)
            box([rng.uniform(0.004, 0.01), 2.0, 0.005], eye + view * rail_distance + x_axis * side, rotation, contrast)
        # Cables: thin dark bars at random angles.
        for i in range(rng.integers(2, 6)):
            angle = rng.uniform(0, math.pi)
            spin = np.array([[math.cos(angle), -math.sin(angle), 0], [math.sin(angle), math.cos(angle), 0], [0, 0, 1]])
            centre = eye + view * (rail_distance + rng.uniform(0.05, 0.3)) + x_axis * rng.uniform(-0.3, 0.3) + y_axis * rng.uniform(-0.3, 0.3)
            box([1.5, rng.uniform(0.002, 0.006), 0.004], centre, rotation @ spin, [0.05, 0.05, 0.05, 1])
        # A checked table top.
        squares, size = 8, 0.1
        for i in range(squares):
            for k in range(squares):
                if (i + k) % 2 == 0:
                    centre = table_centre + table_rotation[:, 0] * (i - squares / 2 + 0.5) * size \
                        + table_rotation[:, 1] * (k - squares / 2 + 0.5) * size + up * 0.011
                    box([size / 2, size / 2, 0.001], centre, table_rotation, [*(1 - np.array([table_grey] * 3)), 1])


def degrade(rgb, rng, configuration, appearance):
    """Blur, noise and JPEG as a camera and its link would add them."""
    image = Image.fromarray(rgb)
    if configuration != "shaded":
        image = image.filter(ImageFilter.GaussianBlur(appearance["blur_px"]))
    array = np.asarray(image).astype(np.float64)
    array += rng.normal(0, appearance["noise"], array.shape)
    image = Image.fromarray(np.clip(array, 0, 255).astype(np.uint8))
    if configuration != "shaded":
        buffer = io.BytesIO()
        image.save(buffer, format="JPEG", quality=appearance["jpeg_quality"])
        image = Image.open(io.BytesIO(buffer.getvalue())).convert("RGB")
    return image


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("source", help="a set from `bodyschema simulate` (its encoders and ground_truth.json)")
    parser.add_argument("out", help="the foreign set's folder (replaced)")
    parser.add_argument("--truth", required=True, help="where the truth goes: a JSON file outside the set")
    parser.add_argument("--urdf", required=True)
    parser.add_argument("--profile", required=True)
    parser.add_argument("--package-path", default="", help="folders holding package:// meshes, ':'-separated")
    parser.add_argument("--configuration", choices=CONFIGURATIONS, default="cluttered")
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()

    rng = np.random.default_rng(args.seed)
    with open(args.profile, "rb") as f:
        profile = tomllib.load(f)
    with open(os.path.join(args.source, "manifest.json")) as f:
        manifest = json.load(f)
    with open(os.path.join(args.source, "ground_truth.json")) as f:
        offsets = json.load(f)["offsets_deg"]
    with open(os.path.join(args.source, "frames.jsonl")) as f:
        frames = [json.loads(line) for line in f if line.strip()]
    camera_links = {c["name"]: c for c in profile["cameras"]}
    arm = next(a for a in profile["arms"] if a["name"] == manifest["arm"])

    pb.connect(pb.DIRECT)
    robot = Robot(args.urdf, [p for p in args.package_path.split(":") if p], profile)
    missing = [j for j in offsets if j not in robot.joint_index]
    if missing:
        sys.exit(f"render_set: the truth names joints the URDF lacks: {missing}")

    # What is true in this set beyond the joint offsets.
    configuration = args.configuration
    finger_error = {}
    if configuration == "occluded":
        arm_joints = set(arm["joints"])
        side = arm["joints"][0].split("_")[0]
        for name in robot.joint_index:
            if name.startswith(side + "_") and name not in arm_joints and ("hand" in name or any(
                    f in name for f in ("thumb", "index", "middle", "ring", "little", "pinky"))):
                finger_error[name] = float(rng.uniform(-15, 15))
    cameras = []
    for spec in manifest["cameras"]:
        link_spec = camera_links[spec["name"]]
        link_from_camera = np.eye(4)
        link_from_camera[:3, :3] = rotation_rpy(*np.radians(link_spec.get("rpy_deg", [0, 0, 0])))
        link_from_camera[:3, 3] = link_spec.get("xyz", [0, 0, 0])
        rotation_error = [0.0, 0.0, 0.0]
        intrinsics = {k: spec[k] for k in ("fx", "fy", "cx", "cy")}
        if configuration == "camera":
            rotation_error = rng.uniform(-1.5, 1.5, 3).tolist()
            scale = 1 + rng.uniform(-0.02, 0.02)
            intrinsics = {"fx": spec["fx"] * scale, "fy": spec["fy"] * scale,
                          "cx": spec["cx"] * (1 + rng.uniform(-0.02, 0.02)),
                          "cy": spec["cy"] * (1 + rng.uniform(-0.02, 0.02))}
        error = np.eye(4)
        error[:3, :3] = rotation_rpy(*np.radians(rotation_error))
        cameras.append({"name": spec["name"], "link": link_spec["link"], "width": spec["width"], "height": spec["height"],
                        "link_from_camera": link_from_camera @ error, "rotation_error_deg": rotation_error,
                        "intrinsics": intrinsics})

    # An arm whose port the set does not record rests in its profile posture, not at zero
    # (pyCub's zero lifts the arm into the face).
    resting = {j: v for a in profile["arms"] for j, v in zip(a["joints"], a.get("rest_deg", []))}

    def true_joints(frame):
        joints = {**resting, **robot.joint_values_deg(frame["encoders"])}
        for name, offset in offsets.items():
            joints[name] = joints.get(name, 0.0) + offset
        for name, error in finger_error.items():
            joints[name] = joints.get(name, 0.0) + error
        return joints

    # Where the eyes and the hand are over the set, to build the scene around them.
    forearm = arm["joints"][3]  # the elbow: its child link is the forearm
    forearm_link = next(name for name, index in robot.link_index.items() if index == robot.joint_index[forearm])
    eyes, hands, elbows = [], [], []
    for frame in frames:
        robot.set_joints_deg(true_joints(frame))
        eyes.append(robot.link_pose(cameras[0]["link"])[:3, 3])
        hands.append(robot.link_pose(arm["hand"])[:3, 3])
        elbows.append(robot.link_pose(forearm_link)[:3, 3])
    eyes, hands, elbows = np.array(eyes), np.array(hands), np.array(elbows)
    root_to_eye = eyes.mean(axis=0) - robot.link_pose(profile.get("base", "root_link"))[:3, 3]
    up = root_to_eye / np.linalg.norm(root_to_eye)
    Scene(rng, configuration, eyes.mean(axis=0), hands, np.concatenate([hands, elbows]), up)

    # The robot's look: greys of iCub's covers, a light from a random direction.
    for link in robot.links():
        g = rng.uniform(0.35, 0.95)
        pb.changeVisualShape(robot.body, link, rgbaColor=[g, g * rng.uniform(0.95, 1.0), g * rng.uniform(0.9, 1.0), 1])
    light = rng.normal(size=3)
    light[2] = abs(light[2])
    appearance = {
        "light_direction": (light / np.linalg.norm(light)).tolist(),
        "ambient": float(rng.uniform(0.3, 0.6)),
        "diffuse": float(rng.uniform(0.3, 0.7)),
        "specular": float(rng.uniform(0.0, 0.4)),
        "shadow": bool(rng.uniform() < 0.5),
        "blur_px": float(rng.uniform(0.4, 1.0)),
        "noise": float(rng.uniform(1.5, 5.0)),
        "jpeg_quality": int(rng.integers(50, 86)),
    }
    occluder = None
    if configuration == "occluded":
        occluder = box([0.02, 0.02, 0.1], np.zeros(3), np.eye(3), [0.15, 0.3, 0.6, 1])

    shutil.rmtree(args.out, ignore_errors=True)
    os.makedirs(os.path.join(args.out, "frames"))
    true_frames = []
    for frame in frames:
        joints = true_joints(frame)
        robot.set_joints_deg(joints)
        occluded = False
        if occluder is not None:
            occluded = bool(rng.uniform() < 1 / 3)
            place = np.array([0, 0, -100.0])
            if occluded:
                eye = robot.link_pose(cameras[0]["link"])[:3, 3]
                target = robot.link_pose(forearm_link)[:3, 3]
                place = eye + (target - eye) * rng.uniform(0.4, 0.6)
            pb.resetBasePositionAndOrientation(occluder, place.tolist(), [0, 0, 0, 1])
        for camera in cameras:
            world_from_camera = robot.link_pose(camera["link"]) @ camera["link_from_camera"]
            k = camera["intrinsics"]
            _, _, rgba, _, _ = pb.getCameraImage(
                camera["width"], camera["height"],
                viewMatrix=opengl_view(world_from_camera),
                # TinyRenderer samples a pixel at its corner, bodyschema's pinhole at its
                # centre (u = i + 0.5): half a pixel moves one onto the other.
                projectionMatrix=opengl_projection(k["fx"], k["fy"], k["cx"] - 0.5, k["cy"] - 0.5,
                                                   camera["width"], camera["height"]),
                renderer=pb.ER_TINY_RENDERER,
                lightDirection=appearance["light_direction"],
                lightAmbientCoeff=appearance["ambient"],
                lightDiffuseCoeff=appearance["diffuse"],
                lightSpecularCoeff=appearance["specular"],
                shadow=int(appearance["shadow"]),
            )
            rgb = np.reshape(np.asarray(rgba, dtype=np.uint8), (camera["height"], camera["width"], 4))[:, :, :3]
            degrade(rgb, rng, configuration, appearance).save(os.path.join(args.out, frame["images"][camera["name"]]))
        true_frames.append({"index": frame["index"], "joints_deg": {n: joints[n] for n in arm["joints"]},
                            "hand_position_m": robot.link_pose(arm["hand"])[:3, 3].tolist(), "occluded": occluded})

    shutil.copy(os.path.join(args.source, "manifest.json"), args.out)
    shutil.copy(os.path.join(args.source, "frames.jsonl"), args.out)
    truth = {
        "renderer": "pybullet TinyRenderer",
        "configuration": configuration,
        "seed": args.seed,
        "arm": manifest["arm"],
        "offsets_deg": offsets,
        "finger_error_deg": finger_error,
        "camera_rotation_error_deg": {c["name"]: c["rotation_error_deg"] for c in cameras},
        "rendered_intrinsics": {c["name"]: c["intrinsics"] for c in cameras},
        "appearance": appearance,
        "frames": true_frames,
    }
    with open(args.truth, "w") as f:
        json.dump(truth, f, indent=1)
    pb.disconnect()


if __name__ == "__main__":
    main()
