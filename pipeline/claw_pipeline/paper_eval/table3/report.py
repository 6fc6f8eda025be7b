"""The Table 3 report: every row's mean progress per task and training seed, pooled; the paired,
task-stratified tests against Scratch and of CLAW against the baselines; the share of the Oracle's
gain CLAW recovers; the issue's targets, each met or not; and the data-efficiency curve as a PNG.

A trial's score is the episode's progress (the sum of the `claw_ur5` env's stage rewards: 0/1 Push
and Cover, 0-3 Push-Cover; `claw_pipeline.common.reports.read_progress_scores`). Two rows are
compared on the trials they share: the same training seeds and evaluation seeds, index by index
(`claw_pipeline.common.stats.paired_pooled_test`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from scipy import stats

from claw_pipeline.common.recipes import TASK_TITLES
from claw_pipeline.common.reports import read_progress_scores
from claw_pipeline.common.stats import PAIRED_POOLED, paired_pooled_test, score_summary
from claw_pipeline.paper_eval.table3.presets import PRIMARY_ROWS, ROW_TITLES, ROWS

# The paper's Table 3 (a real UR5, 10 trials per cell), printed beside ours for orientation only.
PAPER_TABLE3 = {
    "scratch": {"push_duck": 0.5, "cover_duck": 0.4, "push_and_cover_duck": 0.4},
    "lapa": {"push_duck": 0.7, "cover_duck": 0.5, "push_and_cover_duck": 1.3},
    "adaworld": {"push_duck": 0.6, "cover_duck": 0.6, "push_and_cover_duck": 1.5},
    "claw": {"push_duck": 0.6, "cover_duck": 0.7, "push_and_cover_duck": 1.7},
}
# CLAW against each of these, besides every row against Scratch.
CLAW_AGAINST = ("claw_no_adv", "lapa", "adaworld", "claw_play", "claw_unfrozen")
CURVE_PNG = "table3_curve.png"


def read_trials(path: Path) -> list[float]:
    """One lerobot-eval run's per-trial progress, in its episode order (= evaluation seed order)."""
    return read_progress_scores(path)


def ci95(scores: list[float]) -> list[float] | None:
    """Student-t 95 % interval of the mean (None for fewer than two trials)."""
    s = score_summary(scores)
    if s["n"] < 2:
        return None
    half = float(stats.t.ppf(0.975, s["n"] - 1)) * s["sem"]
    return [s["mean"] - half, s["mean"] + half]


def _cell(per_seed: dict[int, list[float]]) -> dict[str, Any]:
    pooled = [x for seed in sorted(per_seed) for x in per_seed[seed]]
    out = {k: v for k, v in score_summary(pooled).items() if k != "scores"}
    out["ci95"] = ci95(pooled)
    out["per_seed"] = {str(s): {k: v for k, v in score_summary(x).items()} for s, x in sorted(per_seed.items())}
    return out


def compare(scores: dict, a: str, b: str, tasks: list[str], k: int) -> dict[str, Any] | None:
    """Row a − row b on the trials both have (their common training seeds; per seed the first n
    evaluation seeds, n the smaller count), pooled over the tasks by the stratified paired test."""
    pairs, seeds_used, n_pairs = {}, set(), {}
    for task in tasks:
        sa = {s: x for (r, t, kk, s), x in scores.items() if (r, t, kk) == (a, task, k)}
        sb = {s: x for (r, t, kk, s), x in scores.items() if (r, t, kk) == (b, task, k)}
        common = sorted(set(sa) & set(sb))
        if not common:
            continue
        xa, xb = [], []
        for s in common:
            n = min(len(sa[s]), len(sb[s]))
            xa += sa[s][:n]
            xb += sb[s][:n]
        pairs[task], n_pairs[task] = (xa, xb), len(xa)
        seeds_used |= set(common)
    if not pairs:
        return None
    out = paired_pooled_test(pairs)
    out["seeds"], out["pairs"] = sorted(seeds_used), n_pairs
    return out


def curve(scores: dict, tasks: list[str], demo_counts: list[int]) -> dict[str, Any]:
    """{task: {row: {K: cell}}} for the primary rows on the tasks that have a point below the largest K;
    every point uses the seeds the row has at every K (so the curve compares like with like)."""
    out: dict[str, Any] = {}
    for task in tasks:
        ks = sorted({kk for (r, t, kk, _) in scores if t == task and r in PRIMARY_ROWS})
        if len(ks) < 2:
            continue
        out[task] = {}
        for row in PRIMARY_ROWS:
            seeds = None
            for kk in ks:
                have = {s for (r, t, k2, s) in scores if (r, t, k2) == (row, task, kk)}
                seeds = have if seeds is None else seeds & have
            out[task][row] = {str(kk): _cell({s: scores[(row, task, kk, s)] for s in sorted(seeds or ())})
                              for kk in ks if seeds}
    return out


def _targets(tests: dict[str, Any]) -> list[dict[str, Any]]:
    """The issue's targets for --preset=cpu, each with its figure and whether it is met."""
    out = []
    orc = tests.get("oracle − scratch")
    if orc:
        met = orc["difference"] >= 0.2 and orc["p"] < 0.01 and all(v > 0 for v in orc["per_task"].values())
        out.append({"target": "Oracle − Scratch ≥ +0.2 pooled, p < 0.01, positive on every task", "met": met,
                    "value": f"{orc['difference']:+.3f}, p {_p(orc['p'])}, per task "
                             + ", ".join(f"{TASK_TITLES.get(t, t)} {v:+.2f}" for t, v in orc["per_task"].items())})
    claw = tests.get("claw − scratch")
    if claw:
        out.append({"target": "CLAW − Scratch > 0 pooled, p < 0.05", "met": claw["difference"] > 0 and claw["p"] < 0.05,
                    "value": f"{claw['difference']:+.3f}, p {_p(claw['p'])}"})
    if claw and orc:
        gap = orc["difference"]
        share = claw["difference"] / gap if gap > 0 else None
        out.append({"target": "CLAW recovers ≥ 50 % of the Oracle − Scratch gap (pooled)",
                    "met": share is not None and share >= 0.5,
                    "value": "no gap to recover" if share is None else f"{100 * share:.0f} %"})
    for b in ("claw_no_adv", "lapa", "adaworld"):
        t = tests.get(f"claw − {b}")
        if t:
            out.append({"target": f"CLAW ≥ {ROW_TITLES[b]}", "met": t["difference"] >= 0,
                        "value": f"{t['difference']:+.3f}, p {_p(t['p'])}"
                                 + (" (a tie at this power)" if t["p"] >= 0.05 else "")})
    return out


def build_table3(*, preset: str, tasks: list[str], k: int, demo_counts: list[int], evals: dict[tuple, Path],
                 seeds: dict, protocol: dict, root: Path, stages: list, paths: dict, total_wall_s: float) -> dict:
    scores = {key: read_trials(path) for key, path in evals.items()}
    rows = [r for r in ROWS if any(key[0] == r for key in scores)]
    rows += sorted({key[0] for key in scores} - set(rows))  # the unfrozen variants, after the paper's rows
    table = {row: {task: _cell({s: x for (r, t, kk, s), x in scores.items() if (r, t, kk) == (row, task, k)})
                   for task in tasks if any((r, t, kk) == (row, task, k) for (r, t, kk, _) in scores)}
             for row in rows}
    tests: dict[str, Any] = {}
    for row in rows:
        if row != "scratch":
            tests[f"{row} − scratch"] = compare(scores, row, "scratch", tasks, k)
    for b in CLAW_AGAINST:
        if b in rows and "claw" in rows:
            tests[f"claw − {b}"] = compare(scores, "claw", b, tasks, k)
    if "oracle_unfrozen" in rows:
        tests["oracle_unfrozen − oracle"] = compare(scores, "oracle_unfrozen", "oracle", tasks, k)
    tests = {name: t for name, t in tests.items() if t is not None}
    report = {
        "table": 3, "preset": preset, "tasks": tasks, "k": k, "demo_counts": demo_counts,
        "score": "progress per trial = stages reached (sum of the env's stage rewards; Push, Cover 0-1; Push-Cover 0-3)",
        "rows": rows, "row_titles": {r: ROW_TITLES.get(r, r) for r in rows}, "table3": table, "tests": tests,
        "test": PAIRED_POOLED, "targets": _targets(tests), "curve": curve(scores, tasks, demo_counts),
        "paper_table3": PAPER_TABLE3, "seeds": seeds, "protocol": protocol, "stages": stages,
        "total_wall_s": total_wall_s, "paths": paths,
    }
    if report["curve"]:
        report["curve_png"] = str(plot_curve(report["curve"], Path(root) / CURVE_PNG))
    return report


def plot_curve(data: dict[str, Any], path: Path) -> Path:
    """Mean progress against K with 95 % intervals, one panel per task."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(data), figsize=(4.2 * len(data), 3.4), squeeze=False)
    for ax, (task, per_row) in zip(axes[0], data.items()):
        for row, points in per_row.items():
            ks = sorted(points, key=int)
            means = [points[kk]["mean"] for kk in ks]
            lo = [points[kk]["mean"] - (points[kk]["ci95"] or [points[kk]["mean"]] * 2)[0] for kk in ks]
            hi = [(points[kk]["ci95"] or [points[kk]["mean"]] * 2)[1] - points[kk]["mean"] for kk in ks]
            ax.errorbar([int(kk) for kk in ks], means, yerr=[lo, hi], marker="o", capsize=3, label=ROW_TITLES.get(row, row))
        ax.set_title(TASK_TITLES.get(task, task))
        ax.set_xlabel("labelled demos per task (K)")
        ax.set_ylabel("mean progress (95 % interval)")
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=8)
    fig.tight_layout()
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)
    return path


def _p(v: float | None) -> str:
    if v is None:
        return "–"
    return f"{v:.3g}" if v >= 1e-3 else f"{v:.1e}"


def _fmt(cell: dict[str, Any]) -> str:
    ci = cell.get("ci95")
    spread = f" [{ci[0]:.2f}, {ci[1]:.2f}]" if ci else ""
    seeds = cell["per_seed"]
    per_seed = " (" + " / ".join(f"{v['mean']:.2f}" for v in seeds.values()) + ")" if len(seeds) > 1 else ""
    return f"{cell['mean']:.2f}{spread}, n={cell['n']}{per_seed}"


def render_table3(report: dict[str, Any]) -> str:
    tasks, titles = report["tasks"], report["row_titles"]
    head = "| Method | " + " | ".join(TASK_TITLES.get(t, t) for t in tasks) + " |"
    sep = "| --- |" + " --- |" * len(tasks)
    lines = [f"# Table 3: latent-action pretraining on the UR5 tasks (preset {report['preset']}, K = {report['k']})", "",
             f"Score: {report['score']}. Cell: mean progress [Student-t 95 % interval], trials n pooled over the "
             "training seeds (each seed's mean in brackets when there are several).", "", head, sep]
    for row in report["rows"]:
        cells = [(_fmt(report["table3"][row][t]) if t in report["table3"][row] else "–") for t in tasks]
        lines.append(f"| {titles[row]} | " + " | ".join(cells) + " |")
    lines += ["", "The paper's Table 3 (a real UR5, 10 trials per cell; for orientation):", "", head, sep]
    for row, per_task in report["paper_table3"].items():
        lines.append(f"| {ROW_TITLES.get(row, row)} | " + " | ".join(f"{per_task[t]:.1f}" for t in tasks) + " |")
    lines += ["", f"## Tests ({report['test']})", "",
              "| comparison | pooled difference | p | per task | pairs per task | training seeds |",
              "| --- | --- | --- | --- | --- | --- |"]
    for name, t in report["tests"].items():
        per_task = ", ".join(f"{TASK_TITLES.get(k, k)} {v:+.2f}" for k, v in t["per_task"].items())
        pairs = ", ".join(str(v) for v in t["pairs"].values())
        lines.append(f"| {name} | {t['difference']:+.3f} | {_p(t['p'])} ({t['method']}) | {per_task} | {pairs} | "
                     f"{t['seeds']} |")
    lines += ["", "## Targets (issue 37, for --preset=cpu)", "", "| target | ours | met |", "| --- | --- | --- |"]
    lines += [f"| {t['target']} | {t['value']} | {'yes' if t['met'] else 'no'} |" for t in report["targets"]]
    if report.get("curve"):
        lines += ["", "## Data-efficiency curve", "", f"![mean progress against K]({CURVE_PNG})", "",
                  "| task | method | " + " | ".join(f"K={kk}" for kk in next(iter(next(iter(report['curve'].values())).values()))) + " |",
                  "| --- | --- |" + " --- |" * len(next(iter(next(iter(report['curve'].values())).values())))]
        for task, per_row in report["curve"].items():
            for row, points in per_row.items():
                lines.append(f"| {TASK_TITLES.get(task, task)} | {ROW_TITLES.get(row, row)} | "
                             + " | ".join(_fmt(points[kk]) for kk in sorted(points, key=int)) + " |")
    lines += ["", "## Protocol", ""] + [f"- **{k}**: {v}" for k, v in report["protocol"].items()]
    lines += ["", "## Seeds kept by the recorders (none shared between kinds)", ""]
    lines += [f"- {kind}: " + ", ".join(f"{a}..{b}" if a != b else f"{a}" for a, b in runs)
              for kind, runs in report["seeds"].items()]
    lines += ["", "## Stages", "", "| stage | status | wall (s) |", "| --- | --- | --- |"]
    lines += [f"| {st['name']} | {st['status']} | {st['wall_s']:.1f} |" for st in report["stages"]]
    lines += ["", f"Total wall time: {report['total_wall_s']:.0f} s (this invocation; skipped stages keep their first "
              "time above).", ""]
    return "\n".join(lines)
