"""The simulated robot: the Panda arm from `pybullet_data` with our finger end effector.

The arm's URDF and meshes are read at run time from the installed `pybullet_data`
package (never copied into the repository); the finger and the eye-in-hand camera come
from `data/finger/finger.urdf`. `panda_finger_urdf()` splices the two into one URDF in a
cache directory, with absolute mesh paths, so that SAPIEN, PyBullet and Pinocchio all load
the same kinematics and inertias.

Frames: `panda_link0` is the robot base; `finger_tip` (the tool) sits at the ball centre
with z along the finger; `camera_optical` is the camera in the OpenCV convention
(z forward, x right, y down). `tool_T_cam()` is the camera mounting, read from the URDF.
"""

from __future__ import annotations

import copy
import hashlib
import os
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

BASE_FRAME = "panda_link0"
FLANGE_FRAME = "panda_link8"
TOOL_FRAME = "finger_tip"
CAMERA_FRAME = "camera_optical"
ARM_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))

BALL_RADIUS = 0.0125
"""Radius of the finger's ball (m); the tool frame is at its centre."""

# Franka's usual "ready" posture: flange pointing straight down in front of the robot.
Q_READY = np.array([0.0, -np.pi / 4, 0.0, -3 * np.pi / 4, 0.0, np.pi / 2, np.pi / 4])

FINGER_URDF = Path(__file__).resolve().parents[2] / "data" / "finger" / "finger.urdf"

# Flange to finger plate: the same -45 deg about z that the Franka hand uses.
_FLANGE_TO_FINGER_RPY = (0.0, 0.0, -np.pi / 4)
_TINY_INERTIAL = {"mass": "0.001", "inertia": "1e-7"}


def panda_urdf() -> Path:
    """Path of the Panda URDF shipped with `pybullet_data` (imported lazily)."""
    import pybullet_data  # data package only; does not import pybullet

    path = Path(pybullet_data.getDataPath()) / "franka_panda" / "panda.urdf"
    if not path.is_file():
        raise FileNotFoundError(f"pybullet_data has no franka_panda/panda.urdf at {path}")
    return path


def _rpy_to_matrix(rpy) -> np.ndarray:
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx  # URDF: fixed-axis roll, then pitch, then yaw


def _find(el: ET.Element, tag: str) -> ET.Element:
    """The child `<tag>` of a URDF element, which the format requires."""
    child = el.find(tag)
    if child is None:
        raise ValueError(f"URDF <{el.tag} name={el.get('name')!r}> has no <{tag}>")
    return child


def _attr(el: ET.Element, name: str) -> str:
    """The attribute `name` of a URDF element, which the format requires."""
    value = el.get(name)
    if value is None:
        raise ValueError(f"URDF <{el.tag}> has no attribute {name!r}")
    return value


def _origin_to_T(origin: ET.Element | None) -> np.ndarray:
    T = np.eye(4)
    if origin is None:
        return T
    T[:3, :3] = _rpy_to_matrix([float(v) for v in origin.get("rpy", "0 0 0").split()])
    T[:3, 3] = [float(v) for v in origin.get("xyz", "0 0 0").split()]
    return T


def tool_T_cam(finger_urdf: Path | str = FINGER_URDF) -> np.ndarray:
    """Pose of the camera optical frame (OpenCV) in the tool frame `finger_tip`, 4x4."""
    root = ET.parse(finger_urdf).getroot()
    for joint in root.iter("joint"):
        if _find(joint, "child").get("link") == CAMERA_FRAME:
            if _find(joint, "parent").get("link") != TOOL_FRAME:
                raise ValueError(f"{finger_urdf}: {CAMERA_FRAME} must hang from {TOOL_FRAME}")
            return _origin_to_T(joint.find("origin"))
    raise ValueError(f"{finger_urdf} has no joint to {CAMERA_FRAME}")


def flange_T_tool(finger_urdf: Path | str = FINGER_URDF) -> np.ndarray:
    """Pose of `finger_tip` in `panda_link8`, 4x4 (from the finger URDF's fixed joints)."""
    root = ET.parse(finger_urdf).getroot()
    parent_of = {_find(j, "child").get("link"): j for j in root.iter("joint")}
    T = np.eye(4)
    link = TOOL_FRAME
    while link in parent_of:
        joint = parent_of[link]
        T = _origin_to_T(joint.find("origin")) @ T
        link = _attr(_find(joint, "parent"), "link")
    mount = np.eye(4)
    mount[:3, :3] = _rpy_to_matrix(_FLANGE_TO_FINGER_RPY)
    return mount @ T


def _resolve_materials(robot: ET.Element) -> None:
    """Give every `<material name=.../>` reference the colour defined earlier in the file."""
    colours: dict[str, ET.Element] = {}
    for mat in robot.iter("material"):
        colour = mat.find("color")
        name = mat.get("name")
        if colour is not None and name:
            colours.setdefault(name, colour)
        elif colour is None and name in colours:
            mat.append(copy.deepcopy(colours[name]))


def _build_urdf_text() -> str:
    arm_path = panda_urdf()
    mesh_dir = arm_path.parent
    arm = ET.parse(arm_path).getroot()
    finger = ET.parse(FINGER_URDF).getroot()

    keep_links = {f"panda_link{i}" for i in range(9)}
    robot = ET.Element("robot", {"name": "panda_finger"})
    for el in arm:
        if el.tag == "link" and el.get("name") in keep_links:
            robot.append(copy.deepcopy(el))
        elif el.tag == "joint" and _find(el, "child").get("link") in keep_links:
            robot.append(copy.deepcopy(el))

    for mesh in robot.iter("mesh"):
        fn = _attr(mesh, "filename")
        if fn.startswith("package://"):
            fn = fn[len("package://"):]
        path = (mesh_dir / fn).resolve()
        if not path.is_file():
            raise FileNotFoundError(f"Panda mesh {path} missing from pybullet_data")
        mesh.set("filename", str(path))

    # panda_link8 is massless in pybullet_data; PhysX wants a positive mass on every link.
    for link in robot.iter("link"):
        if link.get("name") == FLANGE_FRAME:
            inertial = _find(link, "inertial")
            _find(inertial, "mass").set("value", _TINY_INERTIAL["mass"])
            i = _TINY_INERTIAL["inertia"]
            _find(inertial, "inertia").attrib.update(
                {"ixx": i, "iyy": i, "izz": i, "ixy": "0", "ixz": "0", "iyz": "0"})

    for el in finger:
        if el.tag in ("link", "joint", "material"):
            robot.append(copy.deepcopy(el))
    mount = ET.SubElement(robot, "joint", {"name": "panda_finger_mount", "type": "fixed"})
    ET.SubElement(mount, "parent", {"link": FLANGE_FRAME})
    ET.SubElement(mount, "child", {"link": "finger_base"})
    ET.SubElement(mount, "origin", {"xyz": "0 0 0",
                                    "rpy": " ".join(repr(v) for v in _FLANGE_TO_FINGER_RPY)})
    _resolve_materials(robot)
    ET.indent(robot)
    header = ("<?xml version=\"1.0\"?>\n<!-- generated by backends.panda.robot_model from "
              f"{arm_path} and {FINGER_URDF}; do not edit -->\n")
    return header + ET.tostring(robot, encoding="unicode") + "\n"


def cache_dir() -> Path:
    """Where generated robot files live: $FLATTEN_CACHE or <tmp>/flatten-<uid>."""
    root = os.environ.get("FLATTEN_CACHE") or os.path.join(
        tempfile.gettempdir(), f"flatten-{os.getuid() if hasattr(os, 'getuid') else 'user'}")
    path = Path(root) / "robot"
    path.mkdir(parents=True, exist_ok=True)
    return path


def panda_finger_urdf() -> Path:
    """Write (once per content) and return the combined Panda + finger URDF."""
    text = _build_urdf_text()
    digest = hashlib.sha256(text.encode()).hexdigest()[:12]
    path = cache_dir() / f"panda_finger_{digest}.urdf"
    if not path.is_file() or path.read_text() != text:
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(text)
        tmp.replace(path)  # atomic: parallel test workers never read half a file
    return path
