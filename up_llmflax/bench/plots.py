"""PNG figures of benchmark results and of one MazeNamo run (matplotlib, headless).

* :func:`sr_heatmap` — success rate, configurations × tasks.
* :func:`sr_vs_difficulty` — SR against difficulty, one panel per grid size (the paper's Fig.
  "sr_scale"); suites without a size/difficulty name get one panel with the suites on the x axis.
* :func:`time_distributions` — planning times of the solved problems per task and configuration.
* :func:`pipeline_trace` — one MazeNamo problem through the loop (the paper's Fig. "pipeline"):
  the grid with walls, heavy and light boxes, robot and goal; the object scores as colours; the
  objects Step 1, Step 2 (relaxed) and Step 3 kept; the final plan as the robot's path.
"""

from __future__ import annotations

import logging
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import BenchError
from ..planner import LLMFlaxPlanner
from ..task.from_pddl import task_from_pddl
from ..task.validate import check_plan
from .aggregate import Summary, summarize

log = logging.getLogger(__name__)

LEVELS = ("easy", "medium", "hard", "expert")


def _pyplot():
    try:
        import matplotlib
    except ImportError as exc:
        raise BenchError("plots need matplotlib: pip install 'up-llmflax[bench]'") from exc
    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120, bbox_inches="tight")
    _pyplot().close(fig)
    log.info("wrote %s", path)
    return path


def _axes(summaries: Sequence[Summary]):
    suites = list(dict.fromkeys(s.suite for s in summaries))
    configs = list(dict.fromkeys(s.config for s in summaries))
    by = {(s.suite, s.config): s for s in summaries}
    return suites, configs, by


def sr_heatmap(summaries: Sequence[Summary], path: Path) -> Path:
    plt = _pyplot()
    suites, configs, by = _axes(summaries)
    labels = {s.suite: s.label for s in summaries}
    clabels = {s.config: s.config_label for s in summaries}
    data = [[by[(s, c)].sr if (s, c) in by else math.nan for s in suites] for c in configs]
    fig, ax = plt.subplots(figsize=(1.1 * len(suites) + 2.5, 0.55 * len(configs) + 1.6))
    im = ax.imshow(data, cmap="RdYlGn", vmin=0, vmax=1, aspect="auto")
    ax.set_xticks(range(len(suites)), [labels[s] for s in suites], rotation=30, ha="right")
    ax.set_yticks(range(len(configs)), [clabels[c] for c in configs])
    for i, c in enumerate(configs):
        for j, s in enumerate(suites):
            if (s, c) in by:
                v = by[(s, c)]
                ax.text(j, i, f"{v.sr:.2f}\n{v.solved}/{v.n}", ha="center", va="center", fontsize=8,
                        color="black" if 0.25 < v.sr < 0.85 else "white")
    fig.colorbar(im, ax=ax, label="success rate")
    ax.set_title("Success rate (valid plan within the timeout)")
    return _save(fig, path)


def sr_vs_difficulty(summaries: Sequence[Summary], path: Path, groups: Mapping[str, tuple[str, str]]) -> Path:
    """``groups``: suite -> (group, level), e.g. "10x10_hard" -> ("10x10", "hard")."""
    plt = _pyplot()
    suites, configs, by = _axes(summaries)
    clabels = {s.config: s.config_label for s in summaries}
    panels: dict[str, list[str]] = {}
    for s in suites:
        g, lvl = groups.get(s, ("", ""))
        panels.setdefault(g if lvl else "", []).append(s)
    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 3.6), sharey=True, squeeze=False)
    for ax, (group, members) in zip(axes[0], panels.items()):
        if group:
            members.sort(key=lambda s: LEVELS.index(groups[s][1]) if groups[s][1] in LEVELS else 99)
        xs = list(range(len(members)))
        for k, c in enumerate(configs):  # a small sideways offset keeps equal values visible
            ys = [by[(s, c)].sr if (s, c) in by else math.nan for s in members]
            shift = (k - (len(configs) - 1) / 2) * 0.04
            ax.plot([x + shift for x in xs], ys, marker="o", label=clabels[c])
        ax.set_xticks(xs, [groups[s][1].capitalize() if group else s for s in members])
        ax.set_title(group or "suites")
        ax.set_ylim(-0.05, 1.05)
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("success rate")
    axes[0][-1].legend(loc="lower left", fontsize=8)
    fig.suptitle("Success rate vs difficulty")
    return _save(fig, path)


def time_distributions(rows: Sequence[Mapping[str, Any]], path: Path) -> Path:
    plt = _pyplot()
    suites = list(dict.fromkeys(r["suite"] for r in rows))
    configs = list(dict.fromkeys(r["config"] for r in rows))
    labels = {r["suite"]: r.get("suite_label") or r["suite"] for r in rows}
    clabels = {r["config"]: r.get("config_label") or r["config"] for r in rows}
    cols = min(4, len(suites))
    nrows = math.ceil(len(suites) / cols)
    fig, axes = plt.subplots(nrows, cols, figsize=(3.4 * cols, 2.9 * nrows), squeeze=False)
    for k, suite in enumerate(suites):
        ax = axes[k // cols][k % cols]
        data = [[float(r["seconds"]) for r in rows if r["suite"] == suite and r["config"] == c and
                 r.get("solved") in (True, "True")] for c in configs]
        timeout = max(float(r["timeout"]) for r in rows if r["suite"] == suite)
        ax.boxplot([d or [math.nan] for d in data], showfliers=False)
        for i, d in enumerate(data, 1):
            ax.scatter([i + 0.08 * ((j % 5) - 2) for j in range(len(d))], d, s=9, alpha=0.7, zorder=3)
        ax.axhline(timeout, color="red", lw=0.8, ls="--")
        ax.set_yscale("log")
        ax.set_xticks(range(1, len(configs) + 1), [clabels[c] for c in configs], rotation=35, ha="right",
                      fontsize=8)
        ax.set_title(f"{labels[suite]} (T = {timeout:g} s)", fontsize=9)
    for k in range(len(suites), nrows * cols):
        axes[k // cols][k % cols].axis("off")
    axes[0][0].set_ylabel("seconds (solved)")
    fig.suptitle("Planning time of solved problems (dashed: timeout)")
    fig.tight_layout()
    return _save(fig, path)


def result_plots(rows: Sequence[Mapping[str, Any]], folder: Path) -> list[Path]:
    """The three result figures into ``folder``."""
    summaries = summarize(rows)
    groups = {r["suite"]: (r.get("group", ""), r.get("level", "")) for r in rows}
    return [sr_heatmap(summaries, folder / "sr_heatmap.png"),
            sr_vs_difficulty(summaries, folder / "sr_vs_difficulty.png", groups),
            time_distributions(rows, folder / "time_distributions.png")]


# ------------------------------------------------------------------------- pipeline trace
@dataclass(frozen=True)
class Maze:
    size: int
    cell_of: dict[str, int]        # pos name -> cell index
    obstacle_at: dict[str, int]    # obstacle -> cell index
    kind: dict[str, str]           # obstacle -> wall | heavy | light
    robot: int
    goal: int | None


def maze_of(task) -> Maze:
    """The MazeNamo grid of a task (``oat``/``rat`` facts, cells ``p<k>`` numbered row by row)."""
    cells = {o: int(m.group(1)) for o, t in task.objects.items() if t == "pos" and (m := re.fullmatch(r"p(\d+)", o))}
    if not cells:
        raise BenchError("the pipeline trace draws MazeNamo problems: no cells named p<k> of type pos")
    size = math.isqrt(max(cells.values()) + 1)
    if size * size != max(cells.values()) + 1:
        raise BenchError(f"{len(cells)} cells do not make a square grid")
    heavy = {f[1] for f in task.init if f[0] == "isheavy"}
    light = {f[1] for f in task.init if f[0] == "islight"}
    at = {f[1]: cells[f[2]] for f in task.init if f[0] == "oat" and f[2] in cells}
    kind = {o: "heavy" if o in heavy else "light" if o in light else "wall" for o in at}
    robot = next(cells[f[2]] for f in task.init if f[0] == "rat")
    goal = next((cells[lit.fact[2]] for lit in task.goal if lit.fact[0] == "rat"), None)
    return Maze(size, cells, at, kind, robot, goal)


COLOURS = {"wall": "#404040", "heavy": "#8c510a", "light": "#dfc27d"}


def _draw(ax, maze: Maze, title: str, kept: frozenset[str] | None = None,
          scores: Mapping[str, float] | None = None, path: Sequence[int] = ()):
    from matplotlib.patches import Rectangle

    n = maze.size
    ax.set_xlim(0, n)
    ax.set_ylim(0, n)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    cmap = _pyplot().get_cmap("viridis")
    pos_name = {i: p for p, i in maze.cell_of.items()}

    def xy(i: int) -> tuple[int, int]:  # cells are numbered row by row from the top left
        return i % n, n - 1 - i // n

    for i in range(n * n):
        x, y = xy(i)
        p = pos_name.get(i)
        face = "white"
        if scores is not None and p in scores:
            face = cmap(scores[p])
        elif kept is not None and p not in kept:
            face = "#e0e0e0"
        ax.add_patch(Rectangle((x, y), 1, 1, facecolor=face, edgecolor="#cccccc", lw=0.3))
    for o, i in maze.obstacle_at.items():
        x, y = xy(i)
        colour = cmap(scores.get(o, 0.0)) if scores is not None else COLOURS[maze.kind[o]]
        gone = kept is not None and o not in kept
        ax.add_patch(Rectangle((x + 0.12, y + 0.12), 0.76, 0.76, facecolor="none" if gone else colour,
                               edgecolor=COLOURS[maze.kind[o]], lw=1.2 if scores is not None else 0.6,
                               ls=":" if gone else "-"))
    if path:
        ax.plot([xy(i)[0] + 0.5 for i in path], [xy(i)[1] + 0.5 for i in path], color="#d62728", lw=2, zorder=4)
    ax.plot(xy(maze.robot)[0] + 0.5, xy(maze.robot)[1] + 0.5, "o", color="#1f77b4", ms=8, zorder=5)
    if maze.goal is not None:
        ax.plot(xy(maze.goal)[0] + 0.5, xy(maze.goal)[1] + 0.5, "*", color="#2ca02c", ms=13, zorder=5)
    ax.set_title(title, fontsize=9)


def pipeline_trace(domain: Path, problem: Path, params: Mapping[str, Any], timeout: float, path: Path) -> Path:
    """Solve one MazeNamo problem in this process and draw what each stage kept."""
    plt = _pyplot()
    task = task_from_pddl(str(domain), str(problem))
    maze = maze_of(task)
    result = LLMFlaxPlanner(**dict(params)).solve_task(task, timeout=timeout)
    total = len(task.objects)

    def last(stage: str):
        return next((a for a in reversed(result.attempts) if a.stage == stage and a.kept is not None), None)

    robot_path: list[int] = []
    if result.plan is not None:
        states: list[frozenset] = []
        check_plan(task, result.plan, states)
        for st in states:
            cell = next((maze.cell_of[f[2]] for f in st if f[0] == "rat"), None)
            if cell is not None and (not robot_path or robot_path[-1] != cell):
                robot_path.append(cell)
    fig, axes = plt.subplots(2, 3, figsize=(12, 9))
    counts = {k: sum(1 for v in maze.kind.values() if v == k) for k in COLOURS}
    _draw(axes[0][0], maze, f"(a) {problem.name}: {total} objects\n"
          f"{counts['wall']} walls, {counts['heavy']} heavy, {counts['light']} light")
    if result.scores:
        _draw(axes[0][1], maze, "(b) object scores (" + str(params.get("scorer", "gnn")) + ")", scores=result.scores)
        sm = plt.cm.ScalarMappable(cmap="viridis", norm=plt.Normalize(0, 1))
        fig.colorbar(sm, ax=axes[0][1], fraction=0.046, pad=0.04)
    else:
        _draw(axes[0][1], maze, "(b) no scores (configuration without a scorer)")
    for ax, stage, name in ((axes[0][2], "step1", "(c) Step 1, threshold pruning"),
                            (axes[1][0], "step2", "(d) Step 2, relaxed task"),
                            (axes[1][1], "step3", "(e) Step 3, complementary expansion")):
        a = last(stage)
        if a is None:
            _draw(ax, maze, f"{name}: not run")
        else:
            _draw(ax, maze, f"{name}\n{len(a.kept)}/{total} objects kept -> {a.status} in {a.seconds:.2f}s",
                  kept=a.kept)
    if result.plan is not None:
        _draw(axes[1][2], maze, f"(f) plan of length {len(result.plan)} from {result.stage}\n"
              f"in {result.seconds:.2f}s", kept=last(result.stage).kept if last(result.stage) else None,
              path=robot_path)
    else:
        _draw(axes[1][2], maze, f"(f) no plan: {result.status}")
    fig.suptitle(f"Pipeline on {problem.parent.name}/{problem.name} "
                 f"(config {params.get('config', 'flax')}, rules {params.get('rules', 'manual')}, T = {timeout:g} s)\n"
                 "dark: walls, brown: heavy, tan: light boxes; dotted: removed; grey cells: pruned; "
                 "blue: robot, green star: goal", fontsize=10)
    fig.tight_layout()
    return _save(fig, path)
