"""Gymnasium env of the CLAW tabletop: a UR5e (or a floating "hand") with a duck, a cup and a target.

Action (Box(-1, 1, (4,)), float32), at 10 Hz: `[dx, dy, dz, grip]`. The first three move the
end-effector (the 2F-85's pinch point between the fingertips, gripper pointing down, yaw fixed) by up
to `MAX_DELTA` = 3 cm per step along world x (away from the arm base), y (to its left) and z (up),
clipped to the workspace; `grip` is absolute: -1 fully open, +1 fully closed. This is what a
teleoperator with a 3-D mouse and a trigger produces.

Observation: `{"pixels": {"front": (H, W, 3) uint8[, "wrist": ...]}, "agent_pos": float32}`. For the
arm, `agent_pos` is the 6 joint angles (rad) + gripper closure in [0, 1] (7-d); for the hand, the
pinch point xyz (m) + closure (4-d). lerobot-eval maps these to `observation.images.front` and
`observation.state`.

Reward: the stage-score increment, so an episode's sum of rewards is the paper's progress score.
`info`: `is_success` (every stage reached), `score`, `stages` (0/1 per stage), `max_score`.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces
from ogbench.manipspace import controllers, lie

from claw_sim.scene import build_ik_arm, build_scene, compile_scene
from claw_sim.tasks import LAYOUTS, SceneState, StageTracker, get_task, sample_layout

MAX_DELTA = 0.03  # metres per control step at |action| = 1
WORKSPACE = np.array([[0.2, -0.36, 0.012], [0.7, 0.36, 0.35]])  # pinch-point bounds
ARM_JOINTS = ("shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3")
HOME_QPOS = np.array([-np.pi / 2, -np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2, 0.0])
TRACKING_SLACK = 0.05
HAND_TRAVEL = 0.032  # finger slide range of the hand


class ClawTabletopEnv(gym.Env):
    """Push Duck / Cover Duck / Push-and-Cover Duck (see module docstring for spaces and score)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        task: str = "push_duck",
        image_size: int = 64,
        embodiment: str = "ur5e",
        wrist_camera: bool = False,
        render_mode: str | None = "rgb_array",
        control_hz: int = 10,
        physics_dt: float = 0.002,
        fast_visuals: bool = True,
        layout: str = "wide",
    ):
        self.spec_task = get_task(task)
        if layout not in LAYOUTS:
            raise ValueError(f"layout={layout!r} is not a claw_ur5 layout; choose one of {list(LAYOUTS)}")
        self.layout = layout
        self.task = self.spec_task.instruction
        self.task_description = self.spec_task.instruction
        self.task_name = task
        self.embodiment = embodiment
        self.image_size = int(image_size)
        self.wrist_camera = wrist_camera
        self.render_mode = render_mode
        self.control_dt = 1.0 / control_hz
        self.metadata = {**self.metadata, "render_fps": control_hz}
        self._n_substeps = int(round(self.control_dt / physics_dt))

        self.model = compile_scene(build_scene(embodiment, self.image_size, wrist_camera, fast_visuals))
        self.model.opt.timestep = physics_dt
        self.data = mujoco.MjData(self.model)
        self._cache_ids()
        self.tracker = StageTracker(self.spec_task)
        self._renderer: mujoco.Renderer | None = None
        self._frame: np.ndarray | None = None

        if embodiment == "ur5e":  # joint angles (rad), closure
            state_low, state_high = np.r_[[-2 * np.pi] * 6, 0.0], np.r_[[2 * np.pi] * 6, 1.0]
        else:  # pinch xyz (m), closure
            state_low, state_high = np.array([-1.0, -1.0, -1.0, 0.0]), np.array([2.0, 1.0, 1.0, 1.0])
        size = (self.image_size, self.image_size, 3)
        cams = {"front": spaces.Box(0, 255, size, np.uint8)}
        if wrist_camera:
            cams["wrist"] = spaces.Box(0, 255, size, np.uint8)
        self.observation_space = spaces.Dict(
            {"pixels": spaces.Dict(cams), "agent_pos": spaces.Box(state_low.astype(np.float32), state_high.astype(np.float32), dtype=np.float32)}
        )
        self.action_space = spaces.Box(-1.0, 1.0, (4,), np.float32)

    # ----------------------------------------------------------------------------------------- set-up

    def _cache_ids(self) -> None:
        m = self.model
        self._duck_qadr = m.jnt_qposadr[m.joint("duck_joint").id]
        self._cup_qadr = m.jnt_qposadr[m.joint("cup_joint").id]
        self._duck_body = m.body("duck").id
        self._cup_body = m.body("cup").id
        self._target_mocap = m.body_mocapid[m.body("target").id]
        body_names = [m.body(i).name for i in range(m.nbody)]
        cup_geoms = {g for g in range(m.ngeom) if m.geom_bodyid[g] == self._cup_body}
        self._cup_geoms = np.array(sorted(cup_geoms))
        if self.embodiment == "ur5e":
            self._arm_qadr = np.array([m.jnt_qposadr[m.joint(f"ur5e/{j}_joint").id] for j in ARM_JOINTS])
            self._arm_dadr = np.array([m.jnt_dofadr[m.joint(f"ur5e/{j}_joint").id] for j in ARM_JOINTS])
            self._arm_act = np.array([m.actuator(f"ur5e/{j}").id for j in ARM_JOINTS])
            self._grip_act = m.actuator("ur5e/robotiq/fingers_actuator").id
            self._grip_qadr = m.jnt_qposadr[m.joint("ur5e/robotiq/right_driver_joint").id]
            self._pinch_site = m.site("ur5e/robotiq/pinch").id
            # OGBench's stiffer PD gains: the arm tracks the IK targets within a control step.
            m.actuator_gainprm[self._arm_act, 0] = [4500, 4500, 4500, 2000, 2000, 500]
            m.actuator_gainprm[self._arm_act, 2] = [-450, -450, -450, -200, -200, -50]
            m.actuator_biasprm[self._arm_act, 1] = -np.array([4500, 4500, 4500, 2000, 2000, 500])
            finger_prefix = ("ur5e/robotiq/left_", "ur5e/robotiq/right_")
            self._ik = controllers.DiffIKController(model=build_ik_arm(), sites=["attachment_site"])
            self._down = lie.SO3(np.array([0.0, 1.0, 0.0, 0.0]))
            self._T_pa = None  # pinch -> attachment transform, measured after the first forward pass
        else:
            self._hand_body = m.body("hand").id
            self._hand_mocap = m.body_mocapid[m.body("hand_mocap").id]
            self._hand_qadr = m.jnt_qposadr[m.joint("hand_joint").id]
            self._finger_qadr = np.array([m.jnt_qposadr[m.joint(f"hand_{s}_slide").id] for s in ("left", "right")])
            self._finger_act = np.array([m.actuator(f"hand_{s}_act").id for s in ("left", "right")])
            finger_prefix = ("hand_left_", "hand_right_")
        self._finger_geoms = []
        for prefix in finger_prefix:
            bodies = {i for i, n in enumerate(body_names) if n.startswith(prefix)}
            self._finger_geoms.append(np.array([g for g in range(m.ngeom) if m.geom_bodyid[g] in bodies]))

    # ----------------------------------------------------------------------------------------- state

    @property
    def ee_pos(self) -> np.ndarray:
        if self.embodiment == "ur5e":
            return self.data.site_xpos[self._pinch_site].copy()
        return self.data.xpos[self._hand_body].copy()

    @property
    def closure(self) -> float:
        if self.embodiment == "ur5e":
            return float(np.clip(self.data.qpos[self._grip_qadr] / 0.8, 0.0, 1.0))
        return float(np.clip(self.data.qpos[self._finger_qadr].mean() / HAND_TRAVEL, 0.0, 1.0))

    @property
    def duck_pos(self) -> np.ndarray:
        return self.data.xpos[self._duck_body].copy()

    @property
    def cup_pos(self) -> np.ndarray:
        return self.data.xpos[self._cup_body].copy()

    @property
    def target_pos(self) -> np.ndarray:
        return self.data.mocap_pos[self._target_mocap, :2].copy()

    def cup_held(self) -> bool:
        """Both fingers touch the cup (any of its geoms)."""
        d = self.data
        if d.ncon == 0:
            return False
        g1, g2 = d.contact.geom1[: d.ncon], d.contact.geom2[: d.ncon]
        on_cup = np.isin(g1, self._cup_geoms) | np.isin(g2, self._cup_geoms)
        touched = []
        for fingers in self._finger_geoms:
            touched.append(bool(np.any(on_cup & (np.isin(g1, fingers) | np.isin(g2, fingers)))))
        return all(touched)

    def scene_state(self) -> SceneState:
        return SceneState(
            duck_pos=self.duck_pos,
            cup_pos=self.cup_pos,
            cup_up_z=float(self.data.xmat[self._cup_body][8]),
            target_pos=self.target_pos,
            cup_held=self.cup_held(),
        )

    def _agent_pos(self) -> np.ndarray:
        if self.embodiment == "ur5e":
            return np.append(self.data.qpos[self._arm_qadr], self.closure).astype(np.float32)
        return np.append(self.ee_pos, self.closure).astype(np.float32)

    # ----------------------------------------------------------------------------------------- control

    def _arm_ik(self, pinch_target: np.ndarray, qpos_from: np.ndarray) -> np.ndarray:
        T_wp = lie.SE3.from_rotation_and_translation(self._down, pinch_target)  # noqa: N806  (T_ab: the transform from frame b to a)
        T_wa = T_wp @ self._T_pa  # noqa: N806
        return self._ik.solve(pos=T_wa.translation(), quat=T_wa.rotation().wxyz, curr_qpos=qpos_from)

    def _apply_action(self, action: np.ndarray) -> None:
        # Integrate a commanded pose (no drift from gravity sag at zero action), kept within
        # TRACKING_SLACK of the real end-effector so it cannot run away while the arm is blocked.
        ee = self.ee_pos
        target = np.clip(self._ee_target + MAX_DELTA * action[:3], ee - TRACKING_SLACK, ee + TRACKING_SLACK)
        target = np.clip(target, WORKSPACE[0], WORKSPACE[1])
        self._ee_target = target
        closure = float((action[3] + 1.0) / 2.0)
        if self.embodiment == "ur5e":
            self.data.ctrl[self._arm_act] = self._arm_ik(target, self.data.qpos[self._arm_qadr])
            self.data.ctrl[self._grip_act] = 255.0 * closure
        else:
            self.data.mocap_pos[self._hand_mocap] = target
            self.data.ctrl[self._finger_act] = HAND_TRAVEL * closure

    # ----------------------------------------------------------------------------------------- gym API

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        layout = sample_layout(self.task_name, self.np_random, self.layout)
        yaw = float(layout["duck_yaw"])
        d.qpos[self._duck_qadr : self._duck_qadr + 7] = [*layout["duck"], 0.001, np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)]
        d.qpos[self._cup_qadr : self._cup_qadr + 7] = [*layout["cup"], 0.001, 1, 0, 0, 0]
        d.mocap_pos[self._target_mocap, :2] = layout["target"]
        start = self.np_random.uniform([0.3, -0.15, 0.2], [0.45, 0.15, 0.28])
        if self.embodiment == "ur5e":
            d.qpos[self._arm_qadr] = HOME_QPOS
            mujoco.mj_forward(m, d)
            if self._T_pa is None:
                self._T_pa = self._measure_pinch_to_attachment()
            q = self._arm_ik(start, HOME_QPOS)
            d.qpos[self._arm_qadr] = q
            d.ctrl[self._arm_act] = q
            d.ctrl[self._grip_act] = 0.0
        else:
            d.mocap_pos[self._hand_mocap] = start
            d.qpos[self._hand_qadr : self._hand_qadr + 7] = [*start, 1, 0, 0, 0]
            d.ctrl[self._finger_act] = 0.0
        self._ee_target = start.copy()
        mujoco.mj_forward(m, d)
        mujoco.mj_step(m, d, nstep=self._n_substeps)  # let the objects settle on the table
        self.tracker.reset()
        self.tracker.update(self.scene_state())
        return self._observe(), self._info()

    def _measure_pinch_to_attachment(self):
        def pose(site: str):
            sid = self.model.site(site).id
            rot = lie.SO3.from_matrix(self.data.site_xmat[sid].reshape(3, 3))
            return lie.SE3.from_rotation_and_translation(rotation=rot, translation=self.data.site_xpos[sid].copy())

        return pose("ur5e/robotiq/pinch").inverse() @ pose("ur5e/attachment_site")

    def step(self, action):
        action = np.clip(np.asarray(action, dtype=np.float64).reshape(4), -1.0, 1.0)
        self._apply_action(action)
        mujoco.mj_step(self.model, self.data, nstep=self._n_substeps)
        reward = float(self.tracker.update(self.scene_state()))
        return self._observe(), reward, self.tracker.done, False, self._info()

    def _info(self) -> dict[str, Any]:
        return {
            "is_success": self.tracker.done,
            "score": self.tracker.score,
            "max_score": len(self.tracker.reached),
            "stages": np.array(self.tracker.reached, dtype=np.int64),
        }

    def _render_camera(self, camera: str) -> np.ndarray:
        if self._renderer is None:
            self._renderer = mujoco.Renderer(self.model, self.image_size, self.image_size)
        self._renderer.update_scene(self.data, camera=camera)
        return self._renderer.render().copy()

    def _observe(self) -> dict[str, Any]:
        self._frame = self._render_camera("front")
        pixels = {"front": self._frame}
        if self.wrist_camera:
            name = "ur5e/robotiq/wrist" if self.embodiment == "ur5e" else "wrist"
            pixels["wrist"] = self._render_camera(name)
        return {"pixels": pixels, "agent_pos": self._agent_pos()}

    def render(self) -> np.ndarray:
        """The front camera frame of the current state (HWC uint8), reused from the last observation."""
        if self._frame is None:
            self._frame = self._render_camera("front")
        return self._frame.copy()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
