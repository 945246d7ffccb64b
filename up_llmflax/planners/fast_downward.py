"""Run the Fast Downward bundled with ``up-fast-downward`` on a task or on PDDL text.

Each call gets its own temporary directory (removed afterwards).  For a plain search
configuration (``lama-first``, any ``--search`` string) the translator and the search binary are
run directly, one after the other, each in its own process group under the call's wall-clock
limit: that saves the driver's start-up (about 0.1 s a call) and tells the two phases apart.
The translator runs in a fork of this process (``fork_translator``, the default), whose copy of
FD's translator modules is imported once: a fresh Python for it would cost its start-up and
those imports again on every call (about 0.2 s, most of a small sub-task's time).
Aliases that need the driver (portfolios, ``--if-unit-cost`` configurations such as
``seq-sat-lama-2011``) go through FD's driver.  On timeout or interruption the whole group is
killed.  With ``grounder="direct"`` a typed STRIPS task is not translated: our own grounding
(:mod:`up_llmflax.task.instantiate`, :mod:`.mutexes`, :mod:`.sas`) writes the search's input in a
forked child, the translator's output at a fraction of its time.  FD's exit code becomes a
:class:`~up_llmflax.results.Status`, and its log is kept on the
outcome, together with what the attempt cost: ground operators, translator and search seconds.
"""

from __future__ import annotations

import atexit
import functools
import importlib.util
import json
import logging
import os
import re
import resource
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path

from ..errors import ConfigError, PlannerError
from ..results import Status
from ..task.model import Task
from ..task.to_pddl import domain_pddl, problem_pddl
from .base import MIN_CALL_SECONDS, PlanOutcome, SubtaskPlanner
from . import cpu_cap, gate, scope
from .child import has_ended, kill_group, run_forked, wait_pid, wait_pids
from .cost import DIRECT_PRIORS
from .sas import integer_costs
from .reaper import REAPER, watched_dir

log = logging.getLogger(__name__)

_LIVE_GROUPS: set[int] = set()
_LIVE_LOCK = threading.Lock()

#: what the translator prints when the goal is not even reachable in the delete relaxation
_RELAXED_UNSOLVABLE = re.compile(r"^(No relaxed solution|Trivially false goal|Simplified to trivially false goal)"
                                 r"! Generating unsolvable task", re.M)


def _downward_dir() -> Path:
    # found, not imported: importing up_fast_downward loads UP's engines (seconds) for nothing
    spec = importlib.util.find_spec("up_fast_downward")
    if spec is None or not spec.submodule_search_locations:  # pragma: no cover - dependency is mandatory
        raise PlannerError("up-fast-downward is not installed (pip install up-fast-downward)")
    path = Path(list(spec.submodule_search_locations)[0]) / "downward"
    if not (path / "fast-downward.py").is_file():
        raise PlannerError(f"Fast Downward driver not found at {path}")
    return path


#: search configurations of ours, named like FD's aliases and accepted wherever they are.
#: ``lama-first-typed`` is ``lama-first`` with type-based exploration (Xie, Müller & Holte, AAAI
#: 2014) as a fifth queue of its alternation: now and then it expands a state drawn at random from
#: a bucket of (FF value, depth), which gets a greedy search off the plateaus where ``lama-first``
#: wanders for seconds.  Boosted preferred-operator queues (1000, as LAMA's) keep it on
#: ``lama-first``'s path while that makes progress, so on tasks without such plateaus both expand
#: nearly the same states.
SEARCH_ALIASES: dict[str, str] = {
    "lama-first-typed": (
        "let(hlm,eval_modify_costs(landmark_sum(lm_factory=lm_reasonable_orders_hps(lm_rhw()),pref=false),"
        "cost_type=one),let(hff,eval_modify_costs(ff(),cost_type=one),"
        "lazy(alt([single(hff),single(hff,pref_only=true),single(hlm),single(hlm,pref_only=true),"
        "type_based([hff,g()])],boost=1000),preferred=[hff,hlm],cost_type=one,reopen_closed=false)))"),
    # the same alternation of greedy queues on the context-enhanced additive heuristic (Helmert &
    # Geffner 2008) in place of FF and landmarks: on generated SokomindPlus 20x20 problems it solves
    # full tasks that no FF-based search finishes in 30 s (and loses others to it; docs/BENCHMARKS.md,
    # "2026-12-25 (afternoon)"); unit costs as lama-first's, plus one on tasks with costs
    "cea-typed": ("let(hcea,eval_modify_costs(cea(),cost_type=one),lazy(alt([single(hcea),single(hcea,pref_only=true),"
                  "type_based([hcea,g()])],boost=1000),preferred=[hcea],cost_type=one,reopen_closed=false))"),
}


@functools.lru_cache(maxsize=1)
def fd_aliases() -> tuple[dict[str, list[str]], frozenset[str]]:
    """FD's own aliases (name -> search arguments, as its driver passes them) and portfolio names.

    Read once per process from the driver's table in a child process, so that FD's ``driver``
    package never lands on our ``sys.path``."""
    code = ("import json, sys; sys.path.insert(0, sys.argv[1]); from driver import aliases; "
            "print(json.dumps([{k: [x.replace(' ', '').replace('\\n', '') for x in v] "
            "for k, v in aliases.ALIASES.items()}, sorted(aliases.PORTFOLIOS)]))")
    out = subprocess.run([sys.executable, "-c", code, str(_downward_dir())], capture_output=True, text=True,
                         timeout=60)
    if out.returncode != 0:
        raise PlannerError(f"cannot read Fast Downward's aliases: {out.stderr.strip()[-500:]}")
    aliases, portfolios = json.loads(out.stdout)
    return aliases, frozenset(portfolios)


#: a companion search to race (``fd_companion``, off by default): greedy on the number of unmet goals,
#: a search that costs next to nothing a state; where a sub-task's state space is small (MazeNamo)
#: it finds the plan or exhausts the space in a fraction of lama's time
COMPANION_SEARCH = "lazy_greedy([goalcount()])"
#: which searches a call runs (``FastDownward.solve``'s ``searches``): both raced, the main one, the companion
RACE, MAIN, COMPANION = "race", "main", "companion"
#: ... or the lead search (``fd_lead``) for its share of the call, then the main one on the same grounding
LEAD = "lead"
SEARCHES = (RACE, MAIN, COMPANION, LEAD)
#: in a race the companion runs this much nicer than the main search: on one core it gets about a
#: quarter of it (the kernel's weights: 335 against 1024), so the main search keeps most of its
#: speed, and a companion that settles a race first is at least about three times faster there
COMPANION_NICE = 5
#: the companion search's memory limit (MiB): a search of a large state space ends there, out of
#: memory, and leaves the core to the main search
COMPANION_MEMORY_MIB = 2048
#: the companion's plan and log files in a call's folder, and the line its result gets in the call's log
COMPANION_PLAN, COMPANION_LOG, COMPANION_LINE = "companion_plan", "companion.log", "Companion search"
#: the lead search's log file in a call's folder, and the line its result gets in the call's log
LEAD_LOG, LEAD_LINE = "lead.log", "Lead search"
#: the lead search's share of a call's time when none is given (``fd_lead_share``)
LEAD_SHARE = 0.2

#: a one-variable task for checking a search configuration when the planner is built
_TINY_SAS = """begin_version
3
end_version
begin_metric
0
end_metric
1
begin_variable
var0
-1
2
Atom at(a)
Atom at(b)
end_variable
0
begin_state
0
end_state
begin_goal
1
0 1
end_goal
1
begin_operator
move a b
0
1
0 0 0 1
1
end_operator
0
"""


@atexit.register
def _kill_leftovers() -> None:  # pragma: no cover - only at interpreter exit
    with _LIVE_LOCK:
        for pgid in list(_LIVE_GROUPS):
            kill_group(pgid)


def _start(cmd: list[str], cwd: str, log_file, deadline: float, stdin=None,
           cpu_seconds: int | None = None) -> subprocess.Popen:
    """Start ``cmd`` in a process group of its own, registered everywhere a group must be (the
    kill list, the watchdog, the call's scopes); end it with :func:`_end`.  Its CPU-time limit:
    ``cpu_seconds`` when given, else a last line of defence past ``deadline`` (:func:`_cpu_limit`)."""
    try:
        proc = subprocess.Popen(cmd, cwd=cwd, stdout=log_file, stderr=subprocess.STDOUT,
                                stdin=stdin if stdin is not None else subprocess.DEVNULL,
                                process_group=0)  # own group, same session: a benchmark runner that
        # kills our session (see up_llmflax.bench.runner) reaches it too
    except OSError as exc:
        raise PlannerError(f"cannot start Fast Downward ({cmd[0]}): {exc}") from exc
    with _LIVE_LOCK:
        _LIVE_GROUPS.add(proc.pid)
    REAPER.add_group(proc.pid)  # killed even if this process is
    _cpu_limit(proc.pid, deadline, cpu_seconds)
    scope.started(proc.pid)  # paused call: it waits stopped (.gate); capped: it ends at its CPU seconds
    return proc


def _end(proc: subprocess.Popen) -> int | None:
    """Kill what is left of ``proc``'s group and reap it; its exit code (None when it was killed)."""
    ended = has_ended(proc.pid)
    scope.ending(proc.pid)
    kill_group(proc.pid)  # the driver starts translate and search as children: kill the whole group
    proc.wait()
    with _LIVE_LOCK:
        _LIVE_GROUPS.discard(proc.pid)
    REAPER.drop_group(proc.pid)
    return proc.returncode if ended else None


def _run(cmd: list[str], cwd: str, log_file, deadline: float, stdin=None,
         tick: Callable[[], bool] | None = None, cpu_seconds: int | None = None) -> tuple[int | None, bool]:
    """Run ``cmd`` in its own process group until ``deadline``; (exit code, timed out).  ``tick``,
    if given, is called about ten times a second while it runs; when it returns True the run is
    stopped (and counts as timed out).  ``cpu_seconds``: the process ends (SIGXCPU) when it has
    used that many CPU seconds; stopped in a pause it uses none."""
    proc = _start(cmd, cwd, log_file, deadline, stdin, cpu_seconds)
    timed_out = True
    try:
        timed_out = not _wait_until(proc, deadline, cpu_cap.watch(tick))
    finally:
        code = _end(proc)
    return (None if timed_out else code), timed_out


#: the search's exit codes that settle a task: a plan (0-3) or a proof that there is none (10, 11)
_CONCLUSIVE = frozenset({0, 1, 2, 3, 10, 11})


def _race(runs: list[tuple[list[str], object, int | None, int]], cwd: str, deadline: float, sas_path: str,
          tick: Callable[[], bool] | None = None) -> tuple[int, int | None, bool]:
    """Run searches side by side on the input at ``sas_path``, each (command, log file, memory
    limit in MiB or None, niceness) in a group of its own, until one settles the task
    (:data:`_CONCLUSIVE`) or all have ended; the rest are killed then.  (index of the run whose
    exit code counts, that code, timed out): the one that settled it, else the first (the main
    search) when it ended."""
    procs: list[subprocess.Popen] = []
    codes: dict[int, int | None] = {}
    try:
        for cmd, log_file, memory, nice in runs:
            with open(sas_path, "rb") as sas:
                proc = _start(cmd, cwd, log_file, deadline, stdin=sas)
            procs.append(proc)
            if memory is not None:
                _memory_limit(proc.pid, memory)
            if nice:
                _lower_priority(proc.pid, nice)
        watch = cpu_cap.watch(tick)
        live = {p.pid: i for i, p in enumerate(procs)}
        while live:
            ended = wait_pids(list(live), deadline, watch, TICK_SECONDS)
            if not ended:
                break
            for pid in ended:
                i = live.pop(pid)
                codes[i] = _end(procs[i])
                if codes[i] in _CONCLUSIVE:
                    return i, codes[i], False
    finally:
        for p in procs:
            if p.returncode is None:
                _end(p)
    if 0 in codes:
        return 0, codes[0], False
    return 0, None, True


def _lower_priority(pid: int, nice: int) -> None:
    """Make a started process ``nice`` steps nicer: on a core it shares, it gets that much less of it."""
    try:
        os.setpriority(os.PRIO_PROCESS, pid, min(19, os.getpriority(os.PRIO_PROCESS, pid) + nice))
    except (OSError, AttributeError):  # ended already, or no priorities here
        pass


def _memory_limit(pid: int, mib: int) -> None:
    """An address-space limit for a started process (a search that runs out of it exits as FD does
    when out of memory)."""
    try:
        resource.prlimit(pid, resource.RLIMIT_AS, (mib << 20, mib << 20))
    except (OSError, ValueError, AttributeError):  # ended already, or no prlimit here
        pass


def _wait_until(proc: subprocess.Popen, deadline: float, tick: Callable[[], bool] | None = None) -> bool:
    """Wait for ``proc`` to end, at most until ``deadline`` (or until ``tick()``, called about every
    :data:`TICK_SECONDS`, says stop); True if it ended (see :func:`.child.wait_pid`).  It is not
    reaped: until the caller reaps it, its CPU seconds can still be read (:mod:`.cpu_cap`)."""
    return wait_pid(proc.pid, deadline, tick, TICK_SECONDS) or has_ended(proc.pid)


def _cpu_limit(pid: int, deadline: float, seconds: int | None = None) -> None:
    """A CPU-time limit of the process's own (its children inherit it): ``seconds`` when given (it
    ends there, SIGXCPU), else a little past the call's deadline, a last line of defence should
    everything else fail."""
    if seconds is None:
        soft = int(max(1.0, deadline - time.monotonic())) + 5
        hard = soft + 5
    else:
        soft, hard = seconds, seconds + 1
    try:
        resource.prlimit(pid, resource.RLIMIT_CPU, (soft, hard))
    except (OSError, ValueError, AttributeError):  # the process has already ended, or no prlimit here
        pass


class FastDownward(SubtaskPlanner):
    """A configured Fast Downward: an alias (default ``lama-first``; FD's or one of
    :data:`SEARCH_ALIASES`) or a search string."""

    name = "fast-downward"
    stoppable = True

    def __init__(self, alias: str | None = "lama-first", search: str | None = None,
                 translate_options: tuple[str, ...] = (), python: str | None = None, fork_translator: bool = True,
                 grounder: str = "translator", companion: str | None = None,
                 companion_memory: int | None = COMPANION_MEMORY_MIB, lead: str | None = None,
                 lead_share: float = LEAD_SHARE):
        if alias and search:
            raise ConfigError("fd_alias / fd_search: give either a Fast Downward alias or a search "
                              "configuration, not both")
        if not alias and not search:
            raise ConfigError("fd_alias / fd_search: give a Fast Downward alias or a search configuration")
        self.alias = alias
        self.search = search
        self.translate_options = tuple(translate_options)
        self.python = python or sys.executable
        if not isinstance(fork_translator, bool):
            raise ConfigError(f"fd_fork_translator: expected true or false, got {fork_translator!r}")
        # a fork runs this interpreter's translator: another Python's is run as a process of its own
        self.fork_translator = fork_translator and os.path.realpath(self.python) == os.path.realpath(sys.executable)
        if grounder not in GROUNDERS:
            raise ConfigError(f"fd_grounder: expected one of {', '.join(GROUNDERS)}, got {grounder!r}")
        self.grounder = grounder
        self.downward = _downward_dir()
        self.driver = self.downward / "fast-downward.py"
        self.search_binary = self.downward / "builds" / "release" / "bin" / "downward"
        self.search_args = self._search_args()
        if companion is not None and (not isinstance(companion, str) or not companion.strip()):
            raise ConfigError(f"fd_companion: expected a Fast Downward search configuration or none, got {companion!r}")
        if companion_memory is not None and (isinstance(companion_memory, bool) or not isinstance(companion_memory, int)
                                             or companion_memory < 64):
            raise ConfigError(f"fd_companion_memory: expected whole MiB of at least 64, got {companion_memory!r}")
        #: a second search raced against the main one on the same grounding (see :func:`_race`)
        self.companion = companion.strip() if companion else None
        self.companion_memory = companion_memory
        if lead is not None and (not isinstance(lead, str) or not lead.strip()):
            raise ConfigError(f"fd_lead: expected a Fast Downward search configuration, one of ours "
                              f"({', '.join(SEARCH_ALIASES)}) or none, got {lead!r}")
        if isinstance(lead_share, bool) or not isinstance(lead_share, (int, float)) or not 0 < lead_share < 1:
            raise ConfigError(f"fd_lead_share: expected a share of a call's time above 0 and below 1, got {lead_share!r}")
        #: a search run first, for ``lead_share`` of a call's time, where the caller asks for it
        #: (``searches=LEAD``; the loop: on the full task); the main search then has the rest.  It
        #: runs as written: unlike the main search's alias, a task's action costs do not change it
        self.lead = None if lead is None else SEARCH_ALIASES.get(lead.strip(), lead.strip())
        self.lead_share = float(lead_share)
        if self.search:
            self._check_search(self.search, "fd_search")
        if self.companion:
            self._check_search(self.companion, "fd_companion")
        if self.lead:
            self._check_search(self.lead, "fd_lead")

    def _check_search(self, search: str, option: str) -> None:
        """Run a search configuration on a one-variable task: a typo fails here, not in every stage."""
        try:
            with tempfile.TemporaryDirectory(prefix="llmflax-fd-check-") as tmp:  # the search writes sas_plan here
                out = subprocess.run([str(self.search_binary), "--search", search], input=_TINY_SAS,
                                     capture_output=True, text=True, timeout=30, cwd=tmp)
        except (OSError, subprocess.TimeoutExpired) as exc:
            raise PlannerError(f"cannot run Fast Downward's search ({self.search_binary}): {exc}") from exc
        if out.returncode not in (0, 1, 2, 3, 11, 12):
            lines = [ln for ln in out.stdout.splitlines() if ln.strip() and not ln.startswith("[t=")]
            raise ConfigError(f"{option}: Fast Downward refuses {search!r}: " + " ".join(lines[:4]))

    def _search_args(self) -> list[str] | None:
        """The search binary's arguments when it can be run directly, else None (use the driver)."""
        if self.search:
            return ["--search", self.search]
        if self.alias in SEARCH_ALIASES:
            return ["--search", SEARCH_ALIASES[self.alias]]
        aliases, portfolios = fd_aliases()
        if self.alias in portfolios:
            return None
        if self.alias not in aliases:
            raise ConfigError(f"fd_alias: Fast Downward has no alias {self.alias!r}; aliases: "
                              f"{', '.join(sorted([*aliases, *SEARCH_ALIASES]))}; portfolios: "
                              f"{', '.join(sorted(portfolios))}")
        args = aliases[self.alias]
        return None if any(a.startswith("--if-") or a == "--always" for a in args) else args

    def command(self, domain: str, problem: str, plan: str) -> list[str]:
        """The driver's command line (for configurations the driver has to run)."""
        cmd = [self.python, str(self.driver), "--plan-file", plan]
        search = self.search or SEARCH_ALIASES.get(self.alias or "")
        if self.alias and not search:
            cmd += ["--alias", self.alias]
        cmd += [domain, problem]
        if self.translate_options:
            cmd += ["--translate-options", *self.translate_options]
        if search:
            cmd += ["--search-options", "--search", search]
        return cmd

    def prepare(self) -> None:
        """Import the translator into this process when it runs forked (a few hundredths of a
        second, otherwise paid by the first call)."""
        if self.fork_translator:
            _translator()

    def direct_grounding(self, task: Task) -> bool:
        """True when a call on ``task`` grounds it itself (``grounder="direct"``): a plain search
        configuration, a typed STRIPS task with integer costs, and ``translate_options`` (the
        translator's) not given."""
        return (self.grounder == "direct" and self.search_args is not None and not self.translate_options
                and task.strips and integer_costs(task))

    def cost_priors(self, task: Task) -> dict[str, float]:
        return dict(DIRECT_PRIORS) if self.direct_grounding(task) else {}

    @property
    def races(self) -> bool:
        """True when a companion search is configured: a call then takes ``searches``."""
        return self.companion is not None

    @property
    def leads(self) -> bool:
        """True when a lead search is configured: a call with ``searches=LEAD`` runs it first."""
        return self.lead is not None

    def solve(self, task: Task, time_limit: float, stop: threading.Event | None = None,
              searches: str = RACE) -> PlanOutcome:
        """Plan for ``task``; a set ``stop`` ends the call at once (it then counts as timed out).
        ``searches`` (one of :data:`SEARCHES`) says which searches run when there is a companion:
        both, raced (the default), or only the main one or only the companion; :data:`LEAD`: the
        lead search (:attr:`lead`) for its share of the time, then the main one alone."""
        if searches not in SEARCHES:
            raise ValueError(f"searches: expected one of {', '.join(SEARCHES)}, got {searches!r}")
        if self.direct_grounding(task):
            outcome = self._solve_grounded(task, time_limit, stop, searches)
            if outcome is not None:
                return outcome
        return self.plan(domain_pddl(task), problem_pddl(task), time_limit, action_costs=task.has_costs, stop=stop,
                         searches=searches)

    def improve(self, task: Task, time_limit: float, on_plan: Callable[[tuple], None],
                stop: threading.Event | None = None) -> PlanOutcome:
        """Anytime planning on ``task``: Fast Downward's :data:`ANYTIME_ALIAS`, each plan it writes
        handed to ``on_plan`` as soon as the file is complete; returns when the configuration has
        finished, the time is up or ``stop`` is set (the last plan, if any, in the outcome)."""
        start = time.monotonic()
        if _no_time(time_limit, None):
            return _NOT_STARTED
        with watched_dir("llmflax-fd-") as tmp:
            d, p, plan = (os.path.join(tmp, n) for n in ("domain.pddl", "problem.pddl", "sas_plan"))
            Path(d).write_text(domain_pddl(task))
            Path(p).write_text(problem_pddl(task))
            seen: list[str] = []

            def tick() -> bool:
                for f in _numbered_plans(tmp)[len(seen):]:
                    text = Path(f).read_text(errors="replace")
                    if not _PLAN_COST.search(text):  # FD writes the cost line last: not complete yet
                        break
                    seen.append(f)
                    on_plan(parse_plan(text))
                return stop is not None and stop.is_set()

            cmd = [self.python, str(self.driver), "--plan-file", plan, "--alias", ANYTIME_ALIAS, d, p,
                   *(["--translate-options", *self.translate_options] if self.translate_options else [])]
            with open(os.path.join(tmp, "fd.log"), "wb") as log_file:
                code, timed_out = _run(cmd, tmp, log_file, start + time_limit, tick=tick)
            tick()
            text = Path(os.path.join(tmp, "fd.log")).read_text(errors="replace")
            return _outcome(code, timed_out, _read_plan(tmp, plan), time.monotonic() - start, text)

    def cost_search_args(self) -> list[str] | None:
        """The search arguments for a task with action costs: an alias that plans with unit costs
        (``cost_type=one``, as lama-first does) plans with each cost plus one instead, as LAMA does on
        tasks with costs, so cheap plans are preferred; a ``search`` of the user's own is left alone."""
        if self.search_args is None or self.search:
            return self.search_args
        return [a.replace("cost_type=one", "cost_type=plusone") for a in self.search_args]

    def plan(self, domain_text: str, problem_text: str, time_limit: float, action_costs: bool = False,
             stop: threading.Event | None = None, searches: str = RACE) -> PlanOutcome:
        """Plan on the given PDDL text within ``time_limit`` wall-clock seconds (``action_costs``:
        the task has action costs, which the search then takes into account).  A set ``stop`` ends
        the call within :data:`TICK_SECONDS` (it then counts as timed out)."""
        start = time.monotonic()
        if _no_time(time_limit, stop):
            return _NOT_STARTED
        deadline = start + time_limit
        with watched_dir("llmflax-fd-") as tmp:
            return self._plan_in(tmp, domain_text, problem_text, start, deadline, action_costs,
                                 None if stop is None else stop.is_set, searches)

    def _plan_in(self, tmp: str, domain_text: str, problem_text: str, start: float, deadline: float,
                 action_costs: bool = False, tick: Callable[[], bool] | None = None,
                 searches: str = RACE) -> PlanOutcome:
        d, p, plan = (os.path.join(tmp, n) for n in ("domain.pddl", "problem.pddl", "sas_plan"))
        Path(d).write_text(domain_text)
        Path(p).write_text(problem_text)
        log_path = os.path.join(tmp, "fd.log")
        settled_by = None
        with open(log_path, "wb") as log_file:
            if self.search_args is None:
                code, timed_out = _run(self.command(d, p, plan), tmp, log_file, deadline, tick=tick)
                phases = None
            else:
                search = self.cost_search_args() if action_costs else self.search_args
                code, timed_out, phases, settled_by = self._direct(d, p, plan, tmp, log_file, deadline, search, tick,
                                                                   searches)
        text = Path(log_path).read_text(errors="replace")
        return _outcome(code, timed_out, _read_plan(tmp, plan, complete_only=timed_out), time.monotonic() - start,
                        text, phases, settled_by)

    def _solve_grounded(self, task: Task, time_limit: float, stop: threading.Event | None,
                        searches: str = RACE) -> PlanOutcome | None:
        """The call with our own grounding (:mod:`.sas`) in a forked child, then FD's search; None
        when the task turns out to be beyond what that grounding writes (costs FD cannot take).
        A paused call's phase seconds leave out its pauses (:mod:`.gate`); a CPU-capped call's are
        its processes' CPU seconds (:class:`_PhaseClock`)."""
        start, phase = time.monotonic(), _PhaseClock()
        if _no_time(time_limit, stop):
            return _NOT_STARTED
        deadline = start + time_limit
        tick = None if stop is None else stop.is_set
        settled_by = None
        with watched_dir("llmflax-fd-") as tmp:
            plan = os.path.join(tmp, "sas_plan")
            log_path = os.path.join(tmp, "fd.log")
            with open(log_path, "wb") as log_file:
                _prepare_grounding(task)
                run = run_forked(functools.partial(_ground_work, task, tmp, deadline), tmp, deadline, stop=tick)
                log_file.write(run.log.encode("utf-8", "replace"))
                log_file.flush()
                translate = phase.seconds()
                result = run.result or {}
                _keep_compiled(result)
                if result.get("unsupported"):
                    log.debug("direct grounding refused the task (%s); using the translator", result["unsupported"])
                    return None
                if run.timed_out or run.stopped or result.get("timed_out"):
                    code, timed_out, phases = None, True, (translate, None)
                elif run.result is None:
                    code, timed_out, phases = (run.exit_code or 1), False, (translate, None)
                elif result.get("unsolvable"):
                    code, timed_out, phases = 10, False, (translate, 0.0)
                else:
                    search = self.cost_search_args() if task.has_costs else self.search_args
                    code, timed_out, searched, settled_by = self._search(tmp, plan, log_file, deadline, search, tick,
                                                                         searches)
                    phases = (translate, searched)
            text = Path(log_path).read_text(errors="replace")
            return _outcome(code, timed_out, _read_plan(tmp, plan, complete_only=timed_out),
                            time.monotonic() - start, text, phases, settled_by)

    def _search(self, tmp: str, plan: str, log_file, deadline: float, search: list[str],
                tick: Callable[[], bool] | None, searches: str = RACE) -> tuple[int | None, bool, float, str | None]:
        """FD's search on ``tmp/output.sas``: the main one, the companion (:attr:`companion`) or
        both raced, or the lead (:attr:`lead`) and then the main one, as ``searches`` says; (exit
        code, timed out, seconds, whose result it is: MAIN or COMPANION after a race or a
        companion's call, LEAD when the lead settled it, None for the main search alone)."""
        phase = _PhaseClock()
        sas_path = os.path.join(tmp, "output.sas")
        main = [str(self.search_binary), *search, "--internal-plan-file", plan]
        if searches == LEAD:
            if self.lead and not (tick is not None and tick()):
                code = self._lead(tmp, plan, log_file, deadline, sas_path, tick)
                if code in _CONCLUSIVE:
                    return code, False, phase.seconds(), LEAD
            searches = MAIN
        if not self.companion or searches == MAIN:
            with open(sas_path, "rb") as sas:
                code, timed_out = _run(main, tmp, log_file, deadline, stdin=sas, tick=tick)
            return code, timed_out, phase.seconds(), None
        other_plan = os.path.join(tmp, COMPANION_PLAN)
        other = [str(self.search_binary), "--search", self.companion, "--internal-plan-file", other_plan]
        runs = [(main, log_file, None, 0)] if searches == RACE else []
        log_file.flush()
        with open(os.path.join(tmp, COMPANION_LOG), "wb") as other_log:
            runs.append((other, other_log, self.companion_memory, COMPANION_NICE if runs else 0))
            winner, code, timed_out = _race(runs, tmp, deadline, sas_path, tick)
        searched = phase.seconds()
        by = COMPANION if runs[winner][0] is other else MAIN
        if by == COMPANION and os.path.exists(other_plan):
            os.replace(other_plan, plan)
        what = ("alone" if searches == COMPANION else
                "settled the task first" if by == COMPANION else "did not settle the task first")
        log_file.write(f"\n{COMPANION_LINE} ({self.companion}): {what} [{searched:.3f}s]\n".encode())
        return code, timed_out, searched, by

    def _lead(self, tmp: str, plan: str, log_file, deadline: float, sas_path: str,
              tick: Callable[[], bool] | None) -> int | None:
        """The lead search on ``sas_path`` for :attr:`lead_share` of the time to ``deadline``, in
        CPU seconds (a paused call's pauses do not use them up); its exit code (None: cut)."""
        seconds = max(1, round(self.lead_share * (deadline - time.monotonic())))
        cmd = [str(self.search_binary), "--search", self.lead, "--internal-plan-file", plan]
        clock = _PhaseClock()
        with open(os.path.join(tmp, LEAD_LOG), "wb") as lead_log, open(sas_path, "rb") as sas:
            code, _ = _run(cmd, tmp, lead_log, deadline, stdin=sas, tick=tick, cpu_seconds=seconds)
        settled = code in _CONCLUSIVE
        what = "settled the task" if settled else f"did not settle the task in {seconds} CPU seconds"
        log_file.write(f"\n{LEAD_LINE} ({self.lead}): {what} [{clock.seconds():.3f}s]\n".encode())
        log_file.flush()
        return code

    def _direct(self, d: str, p: str, plan: str, tmp: str, log_file, deadline: float, search: list[str],
                tick: Callable[[], bool] | None = None, searches: str = RACE):
        """Translator, then search; (exit code, timed out, phase seconds, whose result: see :meth:`_search`)."""
        phase = _PhaseClock()
        args = [d, p, "--sas-file", "output.sas", *self.translate_options]
        if self.fork_translator:
            code, timed_out = _translate_forked(args, tmp, log_file, deadline, tick)
        else:
            code, timed_out = _run([self.python, "-m", "fast_downward.translate", *args], tmp, log_file, deadline,
                                   tick=tick)
        translate = phase.seconds()
        if timed_out:
            return None, True, (translate, None), None
        if code != 0:
            return code, False, (translate, None), None
        log_file.flush()
        if _RELAXED_UNSOLVABLE.search(Path(log_file.name).read_text(errors="replace")):
            return 10, False, (translate, 0.0), None  # FD's "translate unsolvable": no search needed
        code, timed_out, searched, by = self._search(tmp, plan, log_file, deadline, search, tick, searches)
        return code, timed_out, (translate, searched), by


class _PhaseClock:
    """The seconds of a phase of a call: the CPU seconds of its processes when the call is
    CPU-capped (:mod:`.cpu_cap`: the loop's cost model then learns what the cap counts), else
    wall-clock seconds less the time the call was paused (:mod:`.gate`: pauses are not its cost)."""

    def __init__(self):
        self.cap = cpu_cap.current()
        self.cpu0 = self.cap.used() if self.cap is not None else 0.0
        self.t0, self.paused0 = time.monotonic(), gate.paused_seconds()

    def seconds(self) -> float:
        if self.cap is not None:
            return self.cap.used() - self.cpu0
        return time.monotonic() - self.t0 - (gate.paused_seconds() - self.paused0)


#: the outcome of a call that had no time to start
_NOT_STARTED = PlanOutcome(Status.TIMEOUT, None, 0.0, None, "not started: no time left")


def _no_time(time_limit: float, stop: threading.Event | None) -> bool:
    return time_limit < MIN_CALL_SECONDS or (stop is not None and stop.is_set())


#: who grounds a task for FD's search: FD's translator, or our own grounding written as its input
GROUNDERS = ("translator", "direct")
#: what the direct grounding prints: the ground operators it wrote (read like the translator's line)
DIRECT_OPERATORS = "Direct grounding operators"
#: what it prints for a goal unreachable in the delete relaxation (read like the translator's line)
_DIRECT_UNSOLVABLE = "No relaxed solution! Generating unsolvable task (direct grounding: the goal is unreachable)"


def _prepare_grounding(task: Task) -> None:
    """Build, in this process and once per domain, the SAS+ writer's per-schema code
    (:func:`.sas.prepare`), so that the forked grounding child finds it built: what a child
    builds dies with it."""
    from ..task.instantiate import static_predicates
    from .sas import prepare

    if task.strips:
        prepare(task, static_predicates(task))


def _keep_compiled(result: dict) -> None:
    """Compile here the joins a grounding child generated (see :mod:`up_llmflax.task.generated`)."""
    from ..task.generated import compile_source

    for source in result.get("sources", ()):
        compile_source(source)


def _ground_work(task: Task, tmp: str, deadline: float) -> dict:
    """In the forked child: ground ``task``, write ``tmp/output.sas``; the result says what came of it."""
    import gc

    from ..errors import UnsupportedProblemError
    from ..task.instantiate import GroundingTimeout, instantiate, relaxed_goal_reached
    from .mutexes import lifted_groups
    from .sas import sas_task

    # this child builds millions of small tuples that live until it exits, and it makes no cycles
    # worth collecting: the collector's passes over them were a third of a large task's time
    gc.freeze()
    gc.disable()
    try:
        Path("/proc/self/comm").write_text(GROUNDER_NAME)
    except OSError:
        pass
    os.chdir(tmp)  # works in its call's folder, as every Fast Downward process of ours does
    t0 = time.monotonic()
    try:
        grounding = instantiate(task, deadline=deadline)
        t1 = time.monotonic()
        if not relaxed_goal_reached(task, grounding):
            print(f"Direct grounding: {len(grounding.actions)} ground actions [{t1 - t0:.3f}s wall-clock]")
            print(_DIRECT_UNSOLVABLE)
            return {"unsolvable": True, "sources": grounding.sources}
        lifted = lifted_groups(task, grounding, tmp)
        t2 = time.monotonic()
        sas = sas_task(task, grounding, lifted)
    except GroundingTimeout as exc:
        print(exc)
        return {"timed_out": True}
    except UnsupportedProblemError as exc:
        return {"unsupported": str(exc)}
    print(f"Direct grounding: {len(grounding.actions)} ground actions, {len(grounding.reached)} reached facts "
          f"[{t1 - t0:.3f}s wall-clock]")
    print(f"Mutex groups (FD's invariant finder): {len(lifted)} [{t2 - t1:.3f}s wall-clock]")
    if sas.unsolvable:
        print(_DIRECT_UNSOLVABLE)
        return {"unsolvable": True, "sources": grounding.sources}
    Path(tmp, "output.sas").write_text(sas.text)
    print(f"Direct grounding variables: {sas.variables}")
    print(f"{DIRECT_OPERATORS}: {sas.operators}")
    print(f"Building and writing the output: [{time.monotonic() - t2:.3f}s wall-clock]")
    return {"operators": sas.operators, "sources": grounding.sources}


#: the translator's exit codes (FD's driver/returncodes.py) for what its ``__main__`` catches
TRANSLATE_OUT_OF_MEMORY, TRANSLATE_OUT_OF_TIME, TRANSLATE_INPUT_ERROR = 20, 21, 31
#: the forked translator's process name (``ps -o comm``, psutil's ``name()``)
TRANSLATOR_NAME = "fd-translate"
#: the forked direct grounding's process name
GROUNDER_NAME = "llmflax-ground"


@functools.lru_cache(maxsize=1)
def _translator():
    """FD's translator, imported in this process once (before the first fork, so every child
    has it): its ``main``, ``set_options`` and the parser's error class."""
    from fast_downward.translate import pddl_parser
    from fast_downward.translate.main import main
    from fast_downward.translate.options import set_options

    return main, set_options, pddl_parser.ParseError


def _translate_work(tmp: str, args: list[str]) -> dict:
    """In the forked child: translate as ``python -m fast_downward.translate ARGS`` would, in ``tmp``;
    the result holds its exit code (what that command's ``__main__`` makes of each failure)."""
    import gc
    import signal as _signal

    # the garbage collector leaves what this child inherited alone: scanning the parent's objects on
    # every collection would cost time and copy their pages (the translator allocates a lot); and it
    # is off, as in the grounding child: its passes over the translator's objects cost a third of a
    # MazeNamo 12x12 task's translation (9 s against 6 s), for the same peak memory
    gc.freeze()
    gc.disable()
    main, set_options, parse_error = _translator()
    try:  # named so in ps and top (its command line is still this process's)
        Path("/proc/self/comm").write_text(TRANSLATOR_NAME)
    except OSError:
        pass
    _signal.signal(_signal.SIGXCPU, lambda *_: os._exit(TRANSLATE_OUT_OF_TIME))  # the CPU-time limit
    os.chdir(tmp)
    try:
        set_options(args)
        main()
    except SystemExit as exc:  # the translator's own sys.exit(code or message)
        if isinstance(exc.code, str):
            print(exc.code)
        return {"exit_code": exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)}
    except MemoryError:
        print("\nTranslator ran out of memory")
        return {"exit_code": TRANSLATE_OUT_OF_MEMORY}
    except parse_error as exc:
        print(exc)
        return {"exit_code": TRANSLATE_INPUT_ERROR}
    return {"exit_code": 0}


def _translate_forked(args: list[str], tmp: str, log_file, deadline: float,
                      tick: Callable[[], bool] | None) -> tuple[int | None, bool]:
    """The translator in a fork of this process (see the module docstring); (exit code, timed out)."""
    _translator()
    run = run_forked(functools.partial(_translate_work, tmp, args), tmp, deadline, stop=tick)
    log_file.write(run.log.encode("utf-8", "replace"))
    log_file.flush()
    if run.timed_out or run.stopped:
        return None, True
    if run.result is not None:
        return int(run.result["exit_code"]), False
    return (run.exit_code if run.exit_code not in (None, 0) else 1), False


#: how often an anytime run looks for new plan files
TICK_SECONDS = 0.1
#: Fast Downward's anytime configuration: LAMA 2011 (greedy first, then weighted A* with falling
#: weights, each bounded by the best plan's cost)
ANYTIME_ALIAS = "seq-sat-lama-2011"


def _numbered_plans(tmp: str) -> list[str]:
    """``sas_plan.N`` files of an anytime run, in the order they were written."""
    names = [f for f in os.listdir(tmp) if f.startswith("sas_plan.") and f.rsplit(".", 1)[1].isdigit()]
    return [os.path.join(tmp, f) for f in sorted(names, key=lambda f: int(f.rsplit(".", 1)[1]))]


def _read_plan(tmp: str, plan: str, complete_only: bool = False) -> tuple[tuple[str, ...], ...] | None:
    """The plan file, or the last numbered one an anytime configuration wrote; with ``complete_only``
    (the search was killed) the last one FD finished writing (it ends with the plan's cost)."""
    candidates = [plan] if os.path.exists(plan) else []
    numbered = sorted((f for f in os.listdir(tmp) if f.startswith("sas_plan.")),
                      key=lambda f: int(f.rsplit(".", 1)[1]) if f.rsplit(".", 1)[1].isdigit() else -1)
    if numbered:
        candidates = [os.path.join(tmp, f) for f in numbered]
    for path in reversed(candidates):
        text = Path(path).read_text()
        if not complete_only or _PLAN_COST.search(text):
            return parse_plan(text)
    return None


def parse_plan(text: str) -> tuple[tuple[str, ...], ...]:
    """Parse FD's plan format ``(action arg ...)`` per line, ``;`` comments ignored."""
    steps = []
    for line in text.splitlines():
        line = line.split(";", 1)[0].strip()
        if line.startswith("(") and line.endswith(")"):
            steps.append(tuple(line[1:-1].lower().split()))
    return tuple(steps)


_PLAN_COST = re.compile(r"^; cost = ", re.M)  # the last line FD writes to a plan file
_OPERATORS = re.compile(r"^(?:Translator operators|Direct grounding operators): (\d+)", re.M)
_TRANSLATED = re.compile(r"^Done! \[[\d.]+s CPU, ([\d.]+)s wall-clock\]", re.M)
_SEARCHED = re.compile(r"\] Search time: ([\d.]+)s", re.M)


def costs(text: str, phases: tuple[float | None, float | None] | None = None) -> dict:
    """Ground operators, translator seconds and search seconds of one FD call, from its log (and,
    in direct mode, the measured wall time of each phase); fields FD did not reach are None."""
    ops = _OPERATORS.search(text)
    out = {"ground_operators": int(ops.group(1)) if ops else None,
           "translate_seconds": None, "search_seconds": None}
    if phases is not None:
        out["translate_seconds"], out["search_seconds"] = phases
    else:
        done, searched = _TRANSLATED.search(text), _SEARCHED.search(text)
        out["translate_seconds"] = float(done.group(1)) if done else None
        out["search_seconds"] = float(searched.group(1)) if searched else None
    return out


def _outcome(code, timed_out, steps, seconds, text, phases=None, settled_by=None) -> PlanOutcome:
    extra = {**costs(text, phases), "relaxed_unsolvable": bool(_RELAXED_UNSOLVABLE.search(text)),
             "settled_by": settled_by}
    if timed_out:
        if steps is not None:  # an anytime search cut off while looking for a better plan: keep the one found
            return PlanOutcome(Status.SOLVED, steps, seconds, None, text, **extra)
        return PlanOutcome(Status.TIMEOUT, None, seconds, None, text, **extra)
    # exit codes: https://www.fast-downward.org/ExitCodes
    if code in (0, 1, 2, 3) and steps is not None:
        return PlanOutcome(Status.SOLVED, steps, seconds, code, text, **extra)
    status = {10: Status.UNSOLVABLE_PROVEN, 11: Status.UNSOLVABLE_PROVEN, 12: Status.UNSOLVABLE_INCOMPLETE,
              21: Status.TIMEOUT, 23: Status.TIMEOUT, 20: Status.MEMOUT, 22: Status.MEMOUT, 24: Status.MEMOUT}.get(code)
    if status is None:
        log.debug("Fast Downward failed with exit code %s:\n%s", code, text[-2000:])
        status = Status.ERROR
    return PlanOutcome(status, None, seconds, code, text, **extra)
