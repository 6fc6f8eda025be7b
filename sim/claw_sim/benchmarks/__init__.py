"""Recorders for benchmarks written by others (Crafter, Procgen, OGBench Scene), behind `claw-record-env`.

Each recorder module imports its simulator lazily, so importing this package is cheap; see
docs/reference/claw-record-env.md. `ENVS` maps the `--env` names to the recorder class paths.
"""

ENVS = {
    "crafter": "claw_sim.benchmarks.crafter_expert:CrafterRecorder",
    "procgen_climber": "claw_sim.benchmarks.procgen_random:ProcgenRecorder",
    "procgen_jumper": "claw_sim.benchmarks.procgen_random:ProcgenRecorder",
    "procgen_ninja": "claw_sim.benchmarks.procgen_random:ProcgenRecorder",
    "ogbench_scene": "claw_sim.benchmarks.ogbench_oracle:OGBenchSceneRecorder",
}


def make_recorder(name: str, **kwargs):
    """The recorder for `--env=name`; kwargs go to its constructor (task, render, ...)."""
    import importlib

    if name not in ENVS:
        raise ValueError(f"--env={name!r} is not a known benchmark; choose one of {sorted(ENVS)}")
    module, cls = ENVS[name].split(":")
    return getattr(importlib.import_module(module), cls)(name, **kwargs)
