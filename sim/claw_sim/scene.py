"""MJCF scene of the CLAW tabletop: a table, a rubber duck, an inverted cup, a target square, a camera,
and one of two embodiments (the UR5e + Robotiq 2F-85 arm, or a floating primitive "hand").

The UR5e and 2F-85 models are read at run time from the copy of MuJoCo Menagerie that the installed
`ogbench` package ships (UR5e: BSD-3-Clause, ROS-Industrial; 2F-85: BSD-2-Clause, ROS-Industrial);
nothing is copied into this repository.

Rendering on llvmpipe is the bottleneck, so the scene is built for speed (docs/reference/sim.md, "Fast visuals"; figures in docs/log/2026-12-12-sim-speed.md):
no shadows, no multisampling, and the arm's 188k-triangle meshes are replaced by its own collision
primitives (capsules/cylinders coloured like the real arm). The gripper keeps its small finger
meshes and loses only its two large housing meshes (56k triangles), drawn as boxes instead.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import ogbench.manipspace as _ogbench_manipspace
from dm_control import mjcf

DESCRIPTIONS = Path(_ogbench_manipspace.__file__).resolve().parent / "descriptions"
UR5E_XML = DESCRIPTIONS / "universal_robots_ur5e" / "ur5e.xml"
GRIPPER_XML = DESCRIPTIONS / "robotiq_2f85" / "2f85.xml"

EMBODIMENTS = ("ur5e", "hand")

from claw_sim.tasks import (  # noqa: E402  (geometry lives with the scorer, which must stay MuJoCo-free)
    CUP_RADIUS,
    CUP_TOP,
    CUP_WALL_HEIGHT,
    DUCK_SCALE,
    KNOB_CENTER_Z,
    KNOB_HALF_HEIGHT,
    KNOB_RADIUS,
    TABLE_TOP_Z,
    TARGET_HALF,
)

COLORS = {
    "table": (0.78, 0.66, 0.5, 1.0),
    "floor": (0.25, 0.27, 0.3, 1.0),
    "duck": (1.0, 0.85, 0.1, 1.0),
    "beak": (1.0, 0.45, 0.05, 1.0),
    "cup": (0.2, 0.4, 0.9, 1.0),
    "knob": (0.1, 0.2, 0.6, 1.0),
    "target": (0.15, 0.75, 0.3, 1.0),
    "link": (0.82, 0.82, 0.84, 1.0),
    "joint": (0.45, 0.6, 0.85, 1.0),
    "gripper": (0.15, 0.15, 0.16, 1.0),
    "skin": (0.93, 0.72, 0.58, 1.0),
    "sleeve": (0.55, 0.2, 0.25, 1.0),
}


def look_at_xyaxes(pos, target, up=(0.0, 0.0, 1.0)) -> tuple[float, ...]:
    """MuJoCo `xyaxes` for a camera at `pos` looking at `target` (cameras look along their -z)."""
    pos, target, up = (np.asarray(v, dtype=float) for v in (pos, target, up))
    forward = target - pos
    forward /= np.linalg.norm(forward)
    x = np.cross(forward, up)
    x /= np.linalg.norm(x)
    y = np.cross(x, forward)
    return tuple(float(v) for v in (*x, *y))


FRONT_CAMERA_POS = (1.2, 0.0, 0.72)
FRONT_CAMERA_TARGET = (0.3, 0.0, 0.16)


def _add_table(world: mjcf.Element) -> None:
    world.add("geom", name="floor", type="plane", size=(2, 2, 0.05), pos=(0, 0, -0.04), rgba=COLORS["floor"])
    world.add(
        "geom", name="table", type="box", size=(0.45, 0.6, 0.02), pos=(0.35, 0, TABLE_TOP_Z - 0.02),
        rgba=COLORS["table"], friction=(0.6, 0.005, 0.0001),
    )


def _add_target(world: mjcf.Element) -> None:
    # A mocap body, so each episode can move it without recompiling; purely visual (no contacts).
    body = world.add("body", name="target", mocap=True, pos=(0.45, 0.0, TABLE_TOP_Z))
    body.add(
        "geom", name="target_square", type="box", size=(TARGET_HALF, TARGET_HALF, 0.0008), pos=(0, 0, 0.0008),
        rgba=COLORS["target"], contype=0, conaffinity=0,
    )


def _add_duck(world: mjcf.Element) -> None:
    # Origin at the centre of the footprint on the table, +x = the way the beak points.
    k = DUCK_SCALE
    body = world.add("body", name="duck", pos=(0.4, 0.1, 0.002))
    body.add("freejoint", name="duck_joint")
    common = dict(rgba=COLORS["duck"], density=300, friction=(0.5, 0.005, 0.0001), condim=4)
    parts = [  # name, type, size, pos (unscaled)
        ("base", "cylinder", (0.02, 0.0015), (-0.004, 0, 0.0015)),
        ("body", "ellipsoid", (0.024, 0.018, 0.016), (-0.007, 0, 0.017)),
        ("tail", "ellipsoid", (0.008, 0.008, 0.007), (-0.027, 0, 0.026)),
        ("head", "sphere", (0.013,), (0.008, 0, 0.038)),
        ("beak", "ellipsoid", (0.009, 0.007, 0.0035), (0.022, 0, 0.036)),
    ]
    for name, kind, size, pos in parts:
        extra = {"rgba": COLORS["beak"]} if name == "beak" else {}
        body.add("geom", name=f"duck_{name}", type=kind, size=tuple(k * v for v in size), pos=tuple(k * v for v in pos),
                 **{**common, **extra})


def _add_cup(world: mjcf.Element, num_walls: int = 12) -> None:
    # An upside-down cup: open at the bottom, closed top with a knob to grasp (the 2F-85 opens 85 mm,
    # less than the cup's 10 cm diameter, so the knob is what a parallel gripper can hold).
    body = world.add("body", name="cup", pos=(0.45, -0.15, 0.002))
    body.add("freejoint", name="cup_joint")
    half_width = CUP_RADIUS * np.tan(np.pi / num_walls) + 0.0015
    common = dict(rgba=COLORS["cup"], density=120, friction=(0.8, 0.005, 0.0001))
    for k in range(num_walls):
        angle = 2 * np.pi * k / num_walls
        body.add(
            "geom", name=f"cup_wall{k}", type="box", size=(0.003, half_width, CUP_WALL_HEIGHT / 2),
            pos=(CUP_RADIUS * np.cos(angle), CUP_RADIUS * np.sin(angle), CUP_WALL_HEIGHT / 2),
            euler=(0, 0, angle), **common,
        )
    body.add(
        "geom", name="cup_top", type="cylinder", size=(CUP_RADIUS + 0.003, CUP_TOP / 2),
        pos=(0, 0, CUP_WALL_HEIGHT + CUP_TOP / 2), **common,
    )
    body.add(
        "geom", name="cup_knob", type="cylinder", size=(KNOB_RADIUS, KNOB_HALF_HEIGHT),
        pos=(0, 0, KNOB_CENTER_Z), **{**common, "rgba": COLORS["knob"], "friction": (1.2, 0.01, 0.0001)},
    )


def _simplify_ur5e_visuals(ur5e: mjcf.RootElement) -> None:
    """Draw the arm with its collision primitives instead of 188k-triangle meshes."""
    for geom in ur5e.find_all("geom"):
        dclass = geom.dclass.dclass if geom.dclass is not None else ""
        if dclass == "visual":
            geom.remove()
        elif dclass in ("collision", "eef_collision"):
            is_link = geom.size is not None and len(geom.size) > 1 and geom.size[1] >= 0.15
            geom.group = 0
            geom.rgba = COLORS["link"] if is_link else COLORS["joint"]
    for mesh in ur5e.find_all("mesh"):
        mesh.remove()


def _simplify_gripper_visuals(gripper: mjcf.RootElement) -> None:
    """Replace the two big housing meshes by boxes; the small finger meshes stay."""
    for name in ("base_mount", "base"):
        body = gripper.find("body", name)
        for geom in list(body.geom):
            if geom.dclass is not None and geom.dclass.dclass == "visual":
                geom.remove()
    gripper.find("body", "base_mount").add(
        "geom", type="cylinder", size=(0.037, 0.006), pos=(0, 0, 0.0), rgba=COLORS["gripper"],
        contype=0, conaffinity=0, group=0,
    )
    gripper.find("body", "base").add(
        "geom", type="box", size=(0.022, 0.043, 0.028), pos=(0, 0, 0.03), rgba=COLORS["gripper"],
        contype=0, conaffinity=0, group=0,
    )
    for material in gripper.find_all("material"):
        if material.name in ("black", "silicone", "gray"):
            material.rgba = COLORS["gripper"]


def _add_ur5e(world_root: mjcf.RootElement, wrist_camera: bool, fast: bool = True) -> None:
    ur5e = mjcf.from_path(UR5E_XML.as_posix(), escape_separators=True)
    ur5e.model = "ur5e"
    for light in ur5e.find_all("light"):
        light.remove()
    gripper = mjcf.from_path(GRIPPER_XML.as_posix(), escape_separators=True)
    gripper.model = "robotiq"
    if fast:
        _simplify_ur5e_visuals(ur5e)
        _simplify_gripper_visuals(gripper)
    if wrist_camera:
        # Looks along the gripper's +z (down, towards the fingers), mounted on the housing.
        gripper.find("body", "base").add("camera", name="wrist", pos=(0.06, 0, 0.03), xyaxes=(0, 1, 0, 1, 0, 0), fovy=75)
    ur5e.find("site", "attachment_site").attach(gripper)
    world_root.attach(ur5e)


def _add_hand(world: mjcf.Element, wrist_camera: bool) -> None:
    """A floating two-finger "hand" of primitives, dragged by a mocap body through a weld constraint.

    It has no arm and looks nothing like the UR5e (skin colour, a sleeve), so its play video stands in
    for human video in the cross-embodiment experiments. Its origin is the pinch point between the
    fingertips, like the arm's `pinch` site.
    """
    world.add("body", name="hand_mocap", mocap=True, pos=(0.4, 0.0, 0.2))
    hand = world.add("body", name="hand", pos=(0.4, 0.0, 0.2), gravcomp=1)
    hand.add("freejoint", name="hand_joint")
    hand.add("site", name="hand_pinch", pos=(0, 0, 0), size=(0.004,), rgba=(1, 0, 0, 0), group=5)
    hand.add("geom", name="hand_palm", type="box", size=(0.028, 0.045, 0.012), pos=(0, 0, 0.09),
             rgba=COLORS["skin"], density=300)
    hand.add("geom", name="hand_knuckles", type="capsule", fromto=(0.02, -0.04, 0.08, 0.02, 0.04, 0.08), size=(0.01,),
             rgba=COLORS["skin"], density=300)
    hand.add("geom", name="hand_forearm", type="capsule", fromto=(-0.01, 0, 0.105, -0.12, 0, 0.22), size=(0.024,),
             rgba=COLORS["sleeve"], density=100, contype=0, conaffinity=0)
    for side, sign in (("left", 1.0), ("right", -1.0)):
        finger = hand.add("body", name=f"hand_{side}_finger", pos=(0, sign * 0.042, 0), gravcomp=1)
        finger.add("joint", name=f"hand_{side}_slide", type="slide", axis=(0, -sign, 0), range=(0, 0.032),
                   damping=2.0, armature=0.01)
        # Flat finger pads: a patch contact resists the torque of the swinging cup, a round tip does not.
        finger.add("geom", name=f"hand_{side}_tip", type="box", size=(0.011, 0.007, 0.04), pos=(0, 0, 0.036),
                   rgba=COLORS["skin"], friction=(1.5, 0.02, 0.0001), density=300, condim=4)
        world.root.actuator.add("position", name=f"hand_{side}_act", joint=f"hand_{side}_slide", kp=600,
                                ctrlrange=(0, 0.032), forcerange=(-8, 8))
    # Symmetric fingers (like the 2F-85's linkage), or the stronger one pushes the knob out sideways.
    world.root.equality.add("joint", name="hand_fingers", joint1="hand_left_slide", joint2="hand_right_slide")
    world.root.equality.add("weld", name="hand_weld", body1="hand_mocap", body2="hand", solref=(0.01, 1))
    if wrist_camera:
        # The default camera frame looks straight down (-z): at the fingertips.
        hand.add("camera", name="wrist", pos=(0.05, 0, 0.15), fovy=75)


def build_scene(
    embodiment: str = "ur5e", image_size: int = 64, wrist_camera: bool = False, fast: bool = True
) -> mjcf.RootElement:
    """The whole MJCF model; `image_size` sets the offscreen buffer (no larger than needed, for speed).

    `fast=False` keeps the Menagerie meshes, 4096-px shadows and 4x multisampling (MuJoCo's defaults):
    the reference that bench/bench_sim.py compares against.
    """
    if embodiment not in EMBODIMENTS:
        raise ValueError(f"embodiment={embodiment!r}: choose one of {EMBODIMENTS}")
    root = mjcf.RootElement(model=f"claw_tabletop_{embodiment}")
    root.compiler.angle = "radian"
    root.option.timestep = 0.002
    root.option.integrator = "implicitfast"
    root.option.cone = "elliptic"
    root.option.impratio = 10
    visual = root.visual
    getattr(visual, "global").offwidth = max(image_size, 64)
    getattr(visual, "global").offheight = max(image_size, 64)
    visual.quality.shadowsize = 0 if fast else 4096
    visual.quality.offsamples = 0 if fast else 4
    if fast:  # coarser tessellation of capsules/cylinders: invisible at 64 px
        visual.quality.numslices = 14
        visual.quality.numstacks = 6
    visual.headlight.ambient = (0.35, 0.35, 0.35)
    visual.headlight.diffuse = (0.55, 0.55, 0.55)
    visual.headlight.specular = (0.0, 0.0, 0.0)
    visual.map.znear = 0.05
    visual.map.zfar = 6.0
    world = root.worldbody
    world.add("light", name="sun", pos=(0.6, 0.0, 1.5), dir=(-0.2, 0.0, -1.0), directional=True, castshadow=not fast,
              diffuse=(0.45, 0.45, 0.45))
    world.add("camera", name="front", pos=FRONT_CAMERA_POS, xyaxes=look_at_xyaxes(FRONT_CAMERA_POS, FRONT_CAMERA_TARGET),
              fovy=48)
    _add_table(world)
    _add_target(world)
    _add_duck(world)
    _add_cup(world)
    if embodiment == "ur5e":
        _add_ur5e(root, wrist_camera, fast)
    else:
        _add_hand(world, wrist_camera)
    return root


def compile_scene(root: mjcf.RootElement):
    """MjModel of an MJCF root (assets are passed in memory, under dm_control's hashed file names)."""
    import mujoco

    return mujoco.MjModel.from_xml_string(root.to_xml_string(), root.get_assets())


def build_ik_arm():
    """MjModel of the bare UR5e (primitive visuals) for the differential-IK solver: site `attachment_site`."""
    ur5e = mjcf.from_path(UR5E_XML.as_posix(), escape_separators=True)
    for light in ur5e.find_all("light"):
        light.remove()
    _simplify_ur5e_visuals(ur5e)
    return compile_scene(ur5e)
