"""A resumable list of pipeline stages, each one a public command run as a subprocess.

A stage owns one output path. It counts as done only when its marker file exists — the marker is
written after the command exited 0 and its output passed the stage's check — so a run that is
killed mid-stage leaves no marker, and the next run deletes the half-written output and redoes the
stage. Every child's output goes to `logs/<stage>.log`; the console shows a stage header, the
child's progress lines, and the log tail when it fails.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Future, ThreadPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path

# Lines of a child's output worth showing in the compact console mode: tqdm bars, lerobot-train's
# step logs, eval progress and our own CLIs' summaries. Everything is in the log file regardless.
_PROGRESS = re.compile(
    r"(\d+%\|)|(\bstep:\s*\S+)|(it/s\])|(s/it\])|(Episode|episode \d)|(\bpc_success\b)|(PSNR|psnr)"
    r"|(^\[claw)|(wrote|Wrote|saved|Saved)|(Error|error:)"
)
_SHOW_EVERY_S = 2.0


class StageFailed(RuntimeError):
    """A stage's command exited non-zero or its output failed the check."""


@dataclass
class Stage:
    """One step of the pipeline.

    `command` is the argv of a console script (run with the venv's bin dir first on PATH) or None
    for an in-process `func`. `output` is what the stage writes; it is removed before a redo.
    `check` runs after a zero exit and raises with a clear message when the output is unusable;
    `before` runs just before the command (e.g. to prepare its inputs). `deps` names the stages whose
    outputs it reads; with `jobs > 1` a stage starts as soon as they are done.
    """

    name: str
    title: str
    output: Path
    command: list[str] | None = None
    func: Callable[[], None] | None = None
    check: Callable[[], None] | None = None
    before: Callable[[], None] | None = None
    deps: tuple[str, ...] = ()
    env: dict[str, str] = field(default_factory=dict)


@dataclass
class StageResult:
    name: str
    title: str
    status: str  # "ran" | "skipped"
    wall_s: float  # of the run that produced the output (a skipped stage keeps its first figure)
    output: str
    command: list[str] | None
    log: str | None


_PRINT_LOCK = threading.Lock()


def _say(line: str) -> None:
    """One whole line to stdout; stages running in threads never interleave inside a line."""
    with _PRINT_LOCK:
        sys.stdout.write(line + "\n")
        sys.stdout.flush()


def venv_bin() -> Path:
    """The folder of the running interpreter, where every console script of this venv lives."""
    return Path(sys.executable).parent


def cli(name: str) -> str:
    """Absolute path of console script `name` from the same venv as this process."""
    path = venv_bin() / name
    if path.exists():
        return str(path)
    found = shutil.which(name)
    if found is None:
        raise FileNotFoundError(
            f"console script {name!r} not found next to {sys.executable}; install the project with `pip install -e .`"
        )
    return found


class StageRunner:
    """Runs stages in order, skipping finished ones; records timings in the markers."""

    def __init__(self, root: Path, verbose: bool = False, redo: set[str] | None = None, jobs: int = 1):
        self.root = Path(root)
        self.marker_dir = self.root / ".stages"
        self.log_dir = self.root / "logs"
        self.verbose = verbose
        self.redo = set(redo or ())
        if jobs < 1:
            raise ValueError(f"--jobs={jobs} must be at least 1")
        self.jobs = jobs
        self.results: list[StageResult] = []

    def marker(self, name: str) -> Path:
        return self.marker_dir / f"{name}.json"

    def is_done(self, stage: Stage) -> bool:
        return self.marker(stage.name).exists() and stage.output.exists() and stage.name not in self.redo

    def run_all(self, stages: list[Stage]) -> list[StageResult]:
        """Runs the stages in list order, up to `jobs` at once among those whose `deps` are done.

        On a failure no new stage starts; the running ones finish (and get their markers), then the
        first failure is raised. Results come back in list order.
        """
        names = [s.name for s in stages]
        if len(set(names)) != len(names):
            raise ValueError(f"duplicate stage names in {names}")
        unknown = self.redo - set(names)
        if unknown:
            raise ValueError(f"--redo names unknown stages {sorted(unknown)}; stages are {names}")
        for st in stages:
            missing = [d for d in st.deps if d not in names[: names.index(st.name)]]
            if missing:
                raise ValueError(f"stage {st.name} depends on {missing}, which are not earlier stages")
        self.marker_dir.mkdir(parents=True, exist_ok=True)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        n = len(stages)
        counters = {st.name: f"[{i}/{n}]" for i, st in enumerate(stages, 1)}
        results: dict[str, StageResult] = {}
        pending = list(stages)
        failure: BaseException | None = None
        with ThreadPoolExecutor(max_workers=self.jobs) as pool:
            running: dict[Future, Stage] = {}
            while pending or running:
                if failure is None:
                    for st in [s for s in pending if all(d in results for d in s.deps)]:
                        if len(running) >= self.jobs:
                            break
                        pending.remove(st)
                        running[pool.submit(self.run_one, st, counters[st.name])] = st
                if not running:
                    break
                done, _ = wait(running, return_when=FIRST_COMPLETED)
                for fut in done:
                    st = running.pop(fut)
                    try:
                        results[st.name] = fut.result()
                    except BaseException as exc:  # noqa: BLE001  (re-raised below, after the others finish)
                        failure = failure or exc
        if failure is not None:
            raise failure
        self.results = [results[name] for name in names]
        return self.results

    def run_one(self, stage: Stage, counter: str) -> StageResult:
        if self.is_done(stage):
            info = json.loads(self.marker(stage.name).read_text())
            _say(f"{counter} {stage.title} ... skipped (done before in {info['wall_s']:.1f} s)")
            return StageResult(stage.name, stage.title, "skipped", info["wall_s"], str(stage.output),
                               info.get("command"), info.get("log"))
        # No marker (or a forced redo): whatever is there is from an interrupted or stale run.
        self.marker(stage.name).unlink(missing_ok=True)
        _remove(stage.output)
        _say(f"{counter} {stage.title} ...")
        log = self.log_dir / f"{stage.name}.log"
        start = time.perf_counter()
        if stage.before is not None:
            stage.before()
        if stage.command is not None:
            _say("    $ " + " ".join(stage.command))
            self._run_command(stage, log, counter)
        elif stage.func is not None:
            stage.func()
        if stage.check is not None:
            try:
                stage.check()
            except Exception as exc:
                raise StageFailed(f"{counter} {stage.title}: the command succeeded but {exc} (log: {log})") from exc
        if not stage.output.exists():
            raise StageFailed(f"{counter} {stage.title}: finished but wrote nothing at {stage.output} (log: {log})")
        wall = time.perf_counter() - start
        record = {"wall_s": wall, "command": stage.command, "log": str(log), "finished": time.time()}
        tmp = self.marker(stage.name).with_suffix(".tmp")
        tmp.write_text(json.dumps(record, indent=2))
        tmp.replace(self.marker(stage.name))  # atomic: a marker is either absent or complete
        _say(f"{counter} {stage.title} ... done in {wall:.1f} s")
        return StageResult(stage.name, stage.title, "ran", wall, str(stage.output), stage.command, str(log))

    def _run_command(self, stage: Stage, log: Path, counter: str) -> None:
        env = {**os.environ, **stage.env}
        env["PATH"] = f"{venv_bin()}{os.pathsep}{env.get('PATH', '')}"
        env.setdefault("PYTHONUNBUFFERED", "1")  # a piped child would otherwise hold its log lines back
        with open(log, "wb") as fh:
            proc = subprocess.Popen(stage.command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=env)
            assert proc.stdout is not None
            try:
                self._pump(proc.stdout, fh, f"    {counter} " if self.jobs > 1 else "    ")
                rc = proc.wait()
            except BaseException:
                # Ctrl-C / kill of the demo: stop the child too, so the redo starts from a clean slate.
                proc.terminate()
                try:
                    proc.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    proc.kill()
                raise
        if rc != 0:
            tail = log.read_bytes()[-6000:].decode(errors="replace")
            raise StageFailed(f"{stage.title}: `{' '.join(stage.command)}` exited {rc}\n--- log tail ({log}) ---\n{tail}")

    def _pump(self, stream, fh, prefix: str) -> None:
        """Copies the child's output to the log; shows it all (verbose) or progress lines, throttled."""
        pending, last_shown, unshown = b"", 0.0, None
        while True:
            chunk = stream.read1(65536) if hasattr(stream, "read1") else stream.read(65536)
            if not chunk:
                break
            fh.write(chunk)
            fh.flush()  # so `tail -f logs/<stage>.log` follows the child live
            if self.verbose:
                with _PRINT_LOCK:
                    sys.stdout.buffer.write(chunk)
                    sys.stdout.flush()
                continue
            pending += chunk
            # tqdm redraws with \r; treat it as a line end so a moving bar is seen.
            *parts, pending = re.split(rb"[\r\n]", pending)
            for part in parts:
                text = part.decode(errors="replace").rstrip()
                if not text or not _PROGRESS.search(text):
                    continue
                now = time.monotonic()
                if now - last_shown >= _SHOW_EVERY_S or "rror" in text:
                    _say(prefix + text[-160:])
                    last_shown, unshown = now, None
                else:
                    unshown = text
        if unshown is not None:
            _say(prefix + unshown[-160:])


def expand_bare_flags(argv: list[str], names: tuple[str, ...]) -> list[str]:
    """`--quick` → `--quick=true` for the boolean flags in `names` (draccus wants a value)."""
    return [f"{a}=true" if a.startswith("--") and a[2:] in names else a for a in argv]


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)
    elif path.exists() or path.is_symlink():
        path.unlink()
