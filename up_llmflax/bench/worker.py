"""Run one (configuration, problem) and report what happened; the runner starts one process per job.

    python -m up_llmflax.bench.worker JOB.json RESULT.json

The problem is parsed (by UP's PDDL reader) and the engine built before the clock starts (the
worker tells the runner when the timed call starts and ends: :func:`enter_phase`);
``seconds`` is the wall time of the solve call alone, as in the paper.  What that call holds
differs per engine, and is what a user of each pays:

* ``llmflax`` configurations (``pure-fd`` included): converting the UP problem to our task,
  scoring objects, every stage of the loop with each Fast Downward call (writing its PDDL,
  translating, searching), checking the plan on the full task and converting it back. The rule
  artifact and the GNN model of the domain are loaded before the clock (``engine.prepare``), as
  an in-process LLM is loaded when the engine is built;
* ``up:<engine>``: whatever the engine does in ``solve`` (Fast Downward's UP engine writes the
  problem with UP's ``PDDLWriter`` first: ~6 s on a 15x15 MazeNamo problem);
* ``mimir``: its own parse of the PDDL files, grounding and search (no UP writer).

Every plan, whichever engine made it,
is checked by unified-planning's ``SequentialPlanValidator`` on the parsed problem, so an engine
never vouches for its own plans. A plan counts only if it is valid and came within the timeout
(plus :data:`TIME_TOLERANCE` for process scheduling).
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import random
import re
import resource
import sys
import time
import traceback
import warnings
from pathlib import Path
from typing import Any

import numpy as np
from unified_planning.engines import PlanGenerationResultStatus as UPStatus
from unified_planning.engines import ValidationResultStatus
from unified_planning.environment import get_environment
from unified_planning.io import PDDLReader
from unified_planning.shortcuts import OneshotPlanner, PlanValidator

from .. import register
from ..results import PlanningResult, Status
from ..task.to_up import read_pddl
from .configs import ConfigSpec

log = logging.getLogger(__name__)

#: seconds past the timeout a plan may arrive and still count (the engine's own clock and ours differ)
TIME_TOLERANCE = 0.5

#: unified-planning's statuses in our vocabulary
UP_STATUS = {UPStatus.SOLVED_SATISFICING: Status.SOLVED, UPStatus.SOLVED_OPTIMALLY: Status.SOLVED,
             UPStatus.TIMEOUT: Status.TIMEOUT, UPStatus.MEMOUT: Status.MEMOUT,
             UPStatus.UNSOLVABLE_PROVEN: Status.UNSOLVABLE_PROVEN,
             UPStatus.UNSOLVABLE_INCOMPLETELY: Status.UNSOLVABLE_INCOMPLETE,
             UPStatus.UNSUPPORTED_PROBLEM: Status.UNSUPPORTED, UPStatus.INTERNAL_ERROR: Status.ERROR}


@contextlib.contextmanager
def silenced_stdout():
    """Send file descriptor 1 to /dev/null (C++ code that prints past Python's sys.stdout)."""
    sys.stdout.flush()
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed % 2**32)
    if "torch" in sys.modules:
        sys.modules["torch"].manual_seed(seed)


def enter_phase(phase_file: str | None, name: str) -> None:
    """Tell the runner this worker now enters ``name`` ("solve": the timed call; "check": plan
    validation), with the monotonic time it did (:func:`~.runner.phase_deadline`)."""
    if phase_file:
        tmp = Path(phase_file).with_suffix(".tmp")
        tmp.write_text(f"{name} {time.monotonic():.6f}")
        tmp.replace(phase_file)


def _validate(problem, plan) -> bool:
    with PlanValidator(name="sequential_plan_validator") as v:
        return v.validate(problem, plan).status == ValidationResultStatus.VALID


def _solve_up(spec: ConfigSpec, problem, timeout: float, phase_file: str | None = None) -> dict[str, Any]:
    """Our engine or any other unified-planning OneshotPlanner."""
    name = "llmflax" if spec.engine == "llmflax" else spec.up_name
    params = dict(spec.params) if spec.engine == "llmflax" else {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "engine does not support timeout" is expected of some peers
        with OneshotPlanner(name=name, params=params) as planner:
            if hasattr(planner, "prepare"):  # ours: rule artifact and GNN model loaded before the clock
                planner.prepare(problem)
            enter_phase(phase_file, "solve")
            t0 = time.monotonic()
            res = planner.solve(problem, timeout=timeout)
            seconds = time.monotonic() - t0
            enter_phase(phase_file, "check")
    out: dict[str, Any] = {"seconds": seconds, "engine_status": res.status.name,
                           "status": UP_STATUS.get(res.status, Status.ERROR)}
    result = PlanningResult.from_up_metrics(res.metrics or {})
    if result is not None:  # our engine: the typed result behind its answer
        costs = result.planner_costs()
        out.update({"stage": result.stage, "llm_seconds": round(result.llm_seconds, 3),
                    "total_objects": result.total_objects, "attempts": len(result.attempts),
                    "ground_operators": int(costs["ground_operators"]),
                    "translate_seconds": round(costs["translate_seconds"], 3),
                    "search_seconds": round(costs["search_seconds"], 3),
                    "stage_costs": {stage: {k: round(v, 3) for k, v in c.items()}
                                    for stage, c in result.stage_costs().items()},
                    **{f"{stage}_objects": n for stage, n in result.last_objects().items()}})
    if res.plan is not None and out["status"] == Status.SOLVED:
        out["plan"] = res.plan
    if out["status"] in (Status.ERROR, Status.UNSUPPORTED):
        out["error"] = " | ".join(str(m.message) for m in res.log_messages or [])[-2000:] or res.status.name
    return out


def _solve_mimir(spec: ConfigSpec, problem, domain: Path, problem_file: Path, timeout: float,
                 phase_file: str | None = None) -> dict[str, Any]:
    """Mimir's lifted GBFS with FF; its plan goes through UP's PDDL plan reader for the check."""
    import pymimir  # the optional extra "mimir" (GPL-3)

    domain = mimir_readable_domain(pymimir, domain, Path(phase_file).parent if phase_file else None)
    with silenced_stdout():  # Mimir's grounder dumps on C++ stdout
        enter_phase(phase_file, "solve")
        t0 = time.monotonic()
        d = pymimir.Domain(str(domain))
        p = pymimir.Problem(d, str(problem_file))
        search = pymimir.gbfs_lazy if spec.params.get("search", "gbfs-lazy") == "gbfs-lazy" else pymimir.gbfs_eager
        left = max(0.1, timeout - (time.monotonic() - t0))
        result = search(p, p.get_initial_state(), pymimir.FFHeuristic(p), max_time_seconds=left)
        seconds = time.monotonic() - t0
        enter_phase(phase_file, "check")
        steps = [str(a) for a in (result.solution or [])]
    status = {"solved": Status.SOLVED, "unsolvable": Status.UNSOLVABLE_PROVEN, "exhausted": Status.UNSOLVABLE_PROVEN,
              "out_of_time": Status.TIMEOUT}.get(result.status, Status.ERROR)
    out: dict[str, Any] = {"seconds": seconds, "engine_status": result.status, "status": status}
    if status == Status.SOLVED:
        out["plan"] = PDDLReader().parse_plan_string(problem, "\n".join(steps))
    elif status == Status.ERROR:
        out["error"] = f"mimir search ended with status {result.status}"
    return out


_MISSING_REQUIREMENT = re.compile(r"Undefined requirement: (:[\w-]+)")


def mimir_readable_domain(pymimir, domain: Path, folder: Path | None) -> Path:
    """``domain``, or a copy in ``folder`` that declares the requirements Mimir says it lacks.

    Fast Downward and UP accept a domain that uses types without declaring ``:typing`` (IPC
    miconic); Mimir refuses it. Before the clock, the domain alone is parsed (milliseconds) and each
    requirement Mimir names is added, so the peer runs on the same domain, not a rewritten one."""
    text = domain.read_text()
    for _ in range(8):
        try:
            with silenced_stdout():
                pymimir.Domain(str(domain))
            return domain
        except RuntimeError as exc:
            missing = _MISSING_REQUIREMENT.search(str(exc))
            found = re.search(r"\(:requirements", text, re.IGNORECASE)
            if missing is None or folder is None:
                raise
            req = missing.group(1)
            text = (text[:found.end()] + f" {req}" + text[found.end():] if found else
                    re.sub(r"(\(define\s*\(domain[^)]*\))", rf"\1 (:requirements {req})", text, count=1,
                           flags=re.IGNORECASE))
            domain = folder / "mimir-domain.pddl"
            domain.write_text(text)
            log.info("mimir: %s declared for it", req)
    return domain


def _read(domain: Path, problem_file: Path):
    """The UP problem: UP's reader, or, for what it cannot read (``either`` types), ours (which
    rewrites such PDDL into a form it can; see :mod:`up_llmflax.task.to_up`)."""
    try:
        return PDDLReader().parse_problem(str(domain), str(problem_file))
    except Exception as exc:  # noqa: BLE001 - UP's reader raises many types
        log.info("unified-planning cannot read %s (%s): reading it with ours", problem_file, exc)
        return read_pddl(domain, problem_file)


def run(job: dict[str, Any]) -> dict[str, Any]:
    """Solve one job in this process; the result holds no objects, only JSON values."""
    register()
    get_environment().credits_stream = None
    spec = ConfigSpec.from_json(job["config"])
    seed_everything(int(job.get("seed", 0)))
    timeout = float(job["timeout"])
    domain, problem_file = Path(job["domain"]), Path(job["problem"])
    problem = _read(domain, problem_file)
    phase_file = job.get("phase_file")
    if spec.engine == "mimir":
        out = _solve_mimir(spec, problem, domain, problem_file, timeout, phase_file)
    else:
        out = _solve_up(spec, problem, timeout, phase_file)
    plan = out.pop("plan", None)
    out["plan_valid"] = None
    if plan is not None:
        out["plan_length"] = len(plan.actions)
        out["plan_valid"] = _validate(problem, plan)
    out["status"] = judge(out["status"], out["seconds"], out["plan_valid"], timeout)
    if out["status"] == Status.INVALID_PLAN:
        out["error"] = "the plan does not pass unified-planning's SequentialPlanValidator"
    return out


def judge(status: Status, seconds: float, plan_valid: bool | None, timeout: float) -> Status:
    """The row's status: a plan counts only when UP's validator accepts it (else ``invalid-plan``)
    and it came within the timeout plus :data:`TIME_TOLERANCE` (else ``over-time``)."""
    if plan_valid is None:
        return status
    if not plan_valid:
        return Status.INVALID_PLAN
    return Status.OVER_TIME if seconds > timeout + TIME_TOLERANCE else status


def _peak_rss_mb() -> float:
    """Peak resident memory in MB of this process or of its largest finished child (FD), whichever is larger."""
    me = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    kids = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return round(max(me, kids) / 1024.0, 1)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 2:
        print("usage: python -m up_llmflax.bench.worker JOB.json RESULT.json", file=sys.stderr)
        return 2
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    job = json.loads(Path(argv[0]).read_text())
    try:
        out = run(job)
    except Exception as exc:  # noqa: BLE001 - every failure becomes a row, the run goes on
        out = {"status": Status.ERROR, "error": f"{type(exc).__name__}: {exc}"[:2000],
               "traceback": traceback.format_exc()[-4000:]}
    out["max_rss_mb"] = _peak_rss_mb()
    tmp = Path(argv[1]).with_suffix(".tmp")
    tmp.write_text(json.dumps(out, default=str))
    tmp.replace(argv[1])
    return 0


if __name__ == "__main__":
    sys.exit(main())
