"""OGBench Scene (ogbench 1.2.2, `visual-scene-v0`) driven by OGBench's own PlanOracle.

As in the paper's supplement: `pixel_transparent_arm=False` (the arm is drawn opaque), the
`PlanOracle`s with `noise=0`, targets filtered to drawer and button tasks, one target per episode,
episodes up to 1,001 steps that end on the step the target is reached (`info['success']`).

Per episode (seeded): `reset(seed=seed)` randomises the scene (arm, cube, button states, drawer and
window positions) in OGBench's `data_collection` mode, then `set_new_target()` is drawn again until
the target is a button or the drawer (`--task=any`, the default) or the one asked for
(`open_drawer`, `close_drawer`, `push_button`: for per-task lookup sets). A drawer target while
button 0 has locked the drawer is also redrawn: OGBench proposes it on purpose (weight 0.25), but
no oracle can move a locked drawer, and with noise 0 it would only give 1,001 frames of failure.
If 20 draws give no wanted target (say an open drawer when
`open_drawer` is asked for), the scene is laid out again from seed `seed + 1,000,003 k`, k = 1, 2, ...
The episode's task text is the target: `open drawer`, `close drawer` or `push button`. The
oracles plan with numpy's global RNG (timing jitter, the final arm pose); it is seeded from the
episode seed for that call, so a seed replays its episode exactly.

Rendering (`--render`): `default` is OGBench's own visuals (4096² shadow map, 4× MSAA; ~5 frames/s
on this CPU); `fast` shrinks only the shadow map to 1024² (the frames differ from the default by
~0.2/255 on average, so they are what a policy trained or evaluated on OGBench's default sees);
`flat` also drops shadows and multisampling (much faster, but the look changes: ~20/255 mean
difference), for data whose policy is also evaluated with `flat`. docs/log/2026-12-16-benchmarks-recorders.md has timings.
"""

import numpy as np

RENDERS = ("default", "fast", "flat")
TASKS = ("any", "open_drawer", "close_drawer", "push_button")
ACTION_NAMES = ["dx", "dy", "dz", "dyaw", "dgripper"]
DRAWS_PER_RESET = 20
MAX_RESETS = 50
RESEED = 1_000_003


def apply_render(env, render: str) -> None:
    """Sets the render quality of an OGBench manipspace env (and keeps it across recompiles)."""
    if render not in RENDERS:
        raise ValueError(f"--render={render!r}: choose one of {list(RENDERS)}")
    if render == "default":
        return
    u = env.unwrapped

    def patch():
        quality = u._model.vis.quality
        quality.shadowsize = 1024 if render == "fast" else 0
        if render == "flat":
            quality.offsamples = 0
        if u._renderer is not None:  # the GL context holds the shadow map: make a new one
            u._renderer.close()
            u._renderer = None

    compile_model = u.compile_model_and_data

    def compile_and_patch():
        compile_model()
        patch()

    u.compile_model_and_data = compile_and_patch
    if u._model is not None:
        patch()


def target_task(info) -> str:
    task = str(info["privileged/target_task"])
    if task == "drawer":
        return "open_drawer" if float(info["privileged/target_drawer_pos"][0]) < -0.08 else "close_drawer"
    return "push_button" if task == "button" else task


class OGBenchSceneRecorder:
    """`--env=ogbench_scene`: oracle demos of drawer and button tasks, 64 x 64, 20 fps (0.05 s steps)."""

    fps = 20
    tasks = TASKS
    default_max_steps = 1001
    action_feature = {"dtype": "float32", "shape": (5,), "names": ACTION_NAMES}
    action_meanings = None

    def __init__(self, name: str = "ogbench_scene", task: str | None = None, render: str | None = None):
        import gymnasium
        import ogbench  # noqa: F401  (registers the visual-* ids)
        from ogbench.manipspace.oracles.plan.button_plan import ButtonPlanOracle
        from ogbench.manipspace.oracles.plan.drawer_plan import DrawerPlanOracle

        self.name = name
        self.task = task or "any"
        if self.task not in TASKS:
            raise ValueError(f"--task={self.task!r} for ogbench_scene: choose one of {list(TASKS)}")
        self.render = render or "default"
        if self.render not in RENDERS:
            raise ValueError(f"--render={self.render!r}: choose one of {list(RENDERS)}")
        self.env = gymnasium.make(
            "visual-scene-v0", terminate_at_goal=False, mode="data_collection",
            max_episode_steps=100_000, pixel_transparent_arm=False,
        )
        apply_render(self.env, self.render)
        self.oracles = {
            "button": ButtonPlanOracle(env=self.env, noise=0.0),
            "drawer": DrawerPlanOracle(env=self.env, noise=0.0),
        }

    def _wanted(self, info) -> bool:
        task = target_task(info)
        if task not in ("open_drawer", "close_drawer", "push_button"):
            return False
        if task != "push_button" and int(info["privileged/button_0_state"]) == 0:
            return False  # a locked drawer (see the module docstring)
        return self.task == "any" or task == self.task

    def start(self, seed: int):
        """Lays out episode `seed`'s scene with a wanted target: (observation, info, redraws, layouts).
        The evaluation of a policy (`claw-lookup-eval`) starts from here too, without the oracle."""
        u = self.env.unwrapped
        redraws = 0
        for attempt in range(MAX_RESETS):
            # attempt 0 is the episode's seed; a scene where no wanted target can be drawn (e.g. an open
            # drawer for open_drawer, or a locked one) is laid out again from a derived seed
            ob, info = self.env.reset(seed=seed + RESEED * attempt)
            for _ in range(DRAWS_PER_RESET):
                if self._wanted(info):
                    break
                redraws += 1
                u.set_new_target(return_info=False)
                info = u.get_reset_info()
            if self._wanted(info):
                break
        else:
            raise RuntimeError(f"seed {seed}: no {self.task} target in {MAX_RESETS} layouts")
        return (u.compute_observation() if redraws else ob), info, redraws, attempt + 1

    def episode(self, seed: int, max_steps: int, on_frame) -> dict:
        ob, info, redraws, layouts = self.start(seed)
        task = target_task(info)
        agent = self.oracles[str(info["privileged/target_task"])]
        # The oracles draw their plan's timing jitter and final arm pose from numpy's global RNG when they
        # plan (reset): seed it from the episode seed so an episode replays exactly, then put it back.
        outer = np.random.get_state()
        np.random.seed(seed)
        try:
            agent.reset(ob, info)
        finally:
            np.random.set_state(outer)
        steps, success = 0, False
        while steps < max_steps:
            action = np.clip(np.asarray(agent.select_action(ob, info), np.float32), -1, 1)
            on_frame(ob, action)
            ob, _, _, _, info = self.env.step(action)
            steps += 1
            if info["success"]:
                success = True
                break
        return {"task": task.replace("_", " "), "steps": steps, "success": success, "redraws": redraws, "layouts": layouts}

    def close(self) -> None:
        self.env.close()
