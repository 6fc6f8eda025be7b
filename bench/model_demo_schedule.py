"""What would `make demo` take if some stages cost more or less? A replay of a finished run's schedule.

Reads the stage wall times of a finished claw-demo run (its `report.json`), takes the stage list and
dependencies of the same preset from `claw_pipeline.demo.Pipeline`, and replays claw-demo's scheduler
(`StageRunner.run_all`: list order, up to `jobs` at once among the stages whose deps are done) with
each stage's measured time, optionally scaled. The first line replays the run as measured (it
should land near the run's own wall: contention between the two running stages is in the measured
times, so only the order is modelled); each `--scale` then names stages by prefix and a factor, e.g.

    .venv/bin/python bench/model_demo_schedule.py --report outputs/claw-demo/report.json \
        --scale finetune_=0.5 --scale pretrain_=0.5

models half the fine-tune and pretrain steps. A model, not a measurement: a stage's time also
depends on what runs beside it.
"""

from __future__ import annotations

import argparse
import heapq
import json
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "pipeline"))

from claw_pipeline.demo.cli import DemoConfig  # noqa: E402
from claw_pipeline.demo.pipeline import Pipeline  # noqa: E402


def replay(stages: list[tuple[str, float, tuple[str, ...]]], jobs: int) -> float:
    """The wall time of running `stages` (name, seconds, deps) the way StageRunner.run_all does."""
    clock, done, pending, running = 0.0, set(), list(stages), []
    while pending or running:
        for name, seconds, deps in [s for s in pending if all(d in done for d in s[2])]:
            if len(running) >= jobs:
                break
            pending.remove((name, seconds, deps))
            heapq.heappush(running, (clock + seconds, name))
        if not running:
            raise ValueError(f"stages {[s[0] for s in pending]} wait on deps that never finish")
        clock, name = heapq.heappop(running)
        done.add(name)
    return clock


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--report", type=Path, required=True, help="report.json of a finished claw-demo run")
    ap.add_argument("--preset", default=None, help="default: the report's preset")
    ap.add_argument("--jobs", type=int, default=None, help="default: the preset's")
    ap.add_argument("--scale", action="append", default=[], metavar="PREFIX=FACTOR",
                    help="multiply the time of every stage whose name starts with PREFIX (repeatable)")
    args = ap.parse_args()
    report = json.loads(args.report.read_text())
    measured = {s["name"]: s["wall_s"] for s in report["stages"]}
    with tempfile.TemporaryDirectory() as tmp:
        pipe = Pipeline(DemoConfig(output_dir=Path(tmp), preset=args.preset or report["preset"]))
        graph = [(s.name, s.deps) for s in pipe.stages()]
    missing = [name for name, _ in graph if name not in measured]
    if missing:
        sys.exit(f"{args.report} has no wall time for stages {missing}: was it run with another preset or flags?")
    jobs = args.jobs or pipe.p.jobs
    scales = []
    for item in args.scale:
        prefix, _, factor = item.partition("=")
        if not factor:
            sys.exit(f"--scale {item!r}: expected PREFIX=FACTOR, e.g. finetune_=0.5")
        scales.append((prefix, float(factor)))

    def timed(scaled: list[tuple[str, float]]) -> list[tuple[str, float, tuple[str, ...]]]:
        out = []
        for name, deps in graph:
            factor = 1.0
            for prefix, f in scaled:
                if name.startswith(prefix):
                    factor *= f
            out.append((name, measured[name] * factor, deps))
        return out

    print(f"{args.report}: preset {pipe.p.name}, {len(graph)} stages, {jobs} at a time; "
          f"measured claw-demo wall {report.get('total_wall_s', float('nan')):.0f} s")
    variants = [("as measured", [])] + ([(f"with {', '.join(args.scale)}", scales)] if scales else [])
    for label, scaled in variants:
        stages = timed(scaled)
        wall = replay(stages, jobs)
        print(f"{label:40s} replayed wall {wall:6.0f} s ({wall / 60:4.1f} min), stage sum {sum(s[1] for s in stages):6.0f} s")


if __name__ == "__main__":
    main()
