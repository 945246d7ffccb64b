"""Jobs, one process each, with a hard wall-clock limit; resumable results; local or Dask workers.

Each job runs ``python -m up_llmflax.bench.worker`` in a new session with its own temporary
directory (``TMPDIR``). The engine gets the job's timeout; the runner kills the job's whole session
(the worker, Fast Downward, anything they started) when its solve call runs past ``timeout + grace``
seconds (counted from the call's start, which the worker announces; reading the problem before it
and checking the plan after it have :data:`SETUP_SECONDS` each), records the row as ``hard-limit``
and goes on. The temporary directory is removed either way, so a
killed job leaves no files behind.

Rows are appended to ``rows.jsonl`` as they finish (flushed one by one), so an interrupted run
loses at most the jobs in flight. Starting again with the same output folder skips every job
whose key is already there: configuration name *and* fingerprint (what runs), suite, problem,
timeout, and the digest of what the row measured (:mod:`.provenance`: the domain and problem
files' contents, the rule artifact and model the configuration resolves to, the code).  A job
whose files or code changed runs again; the old row stays in the file but no longer counts.

Timing noise: each worker process runs its numerical libraries with one thread
(``OMP_NUM_THREADS=1`` and friends), and ``pin=True`` binds worker slot *i* to CPU *i*. Use at most
as many workers as cores; more make every time longer and the comparison unfair to whichever
configuration happens to overlap with a heavy neighbour.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import logging
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
import zlib
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from queue import Queue
from typing import Any, Self

from tqdm import tqdm

from ..errors import BenchError
from ..planners.reaper import REAPER
from ..results import Status
from .configs import ConfigSpec
from .provenance import content_key, git_commit, job_content, source_digest
from .suites import Suite

log = logging.getLogger(__name__)

HARD_LIMIT, INTERRUPTED, ERROR = Status.HARD_LIMIT, Status.INTERRUPTED, Status.ERROR
#: the statuses ``--rerun`` may run again: failures of the harness or the machine, not of a configuration
RERUNNABLE = (str(Status.ERROR), str(Status.HARD_LIMIT))
DEFAULT_GRACE = 20.0  # seconds past the timeout a solve call may run before it is killed
#: seconds a worker may take to read a problem (and build the engine) before the timed call, and
#: to check the plan after it: UP's reader needs tens of seconds on a 750-object problem under load
SETUP_SECONDS = 600.0
THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS")

#: the columns of rows.csv, in order
FIELDS = ["benchmark", "suite", "suite_label", "group", "level", "problem", "config", "config_label", "engine",
          "timeout", "seed", "status", "solved", "seconds", "wall_seconds", "plan_length", "plan_valid", "stage",
          "total_objects", "step1_objects", "step2_objects", "step3_objects", "fallback_objects", "ploi_objects",
          "recovery_objects", "attempts", "ground_operators", "translate_seconds", "search_seconds", "stage_costs",
          "llm_seconds", "max_rss_mb", "cpu", "engine_status", "error", "fingerprint", "content_key", "code_version", "commit", "run",
          "finished"]


@dataclass(frozen=True)
class Job:
    config: ConfigSpec
    benchmark: str
    suite: Suite
    problem: Path
    seed: int
    #: what the row will have measured, by content (see :func:`.provenance.job_content`)
    content: tuple[tuple[str, str], ...] = ()

    def base_key(self) -> tuple:
        """The job as named: configuration, suite, problem, timeout (no contents)."""
        return (self.config.name, self.config.fingerprint(), self.suite.name, self.problem.stem,
                float(self.suite.timeout))

    def key(self) -> tuple:
        return self.base_key() + (content_key(dict(self.content)),)

    def to_json(self) -> dict[str, Any]:
        s = self.suite
        return {"config": self.config.to_json(), "benchmark": self.benchmark, "suite": s.name,
                "suite_label": s.label, "group": s.group, "level": s.level, "domain": str(s.domain),
                "problem": str(self.problem), "timeout": s.timeout, "seed": self.seed,
                "content": dict(self.content), "content_key": content_key(dict(self.content))}


def row_key(row: dict[str, Any]) -> tuple:
    """A row's key: its job's :meth:`Job.key` (rows written before contents were keyed have none
    and never match a job)."""
    return base_key(row) + (row.get("content_key", ""),)


def base_key(row: dict[str, Any]) -> tuple:
    return (row["config"], row["fingerprint"], row["suite"], str(row["problem"]), float(row["timeout"]))


def job_seed(base: int, config: str, suite: str, problem: str) -> int:
    """A seed per job that does not depend on the order or the number of jobs."""
    return (base * 1_000_003 + zlib.crc32(f"{config}|{suite}|{problem}".encode())) % 2**31


def make_jobs(configs: Sequence[ConfigSpec], suites: Sequence[Suite], benchmark: str, seed: int = 0) -> list[Job]:
    """Problem-major order: all configurations of a problem run next to each other in time.
    Each job's contents are read now (a missing artifact fails here, before anything runs)."""
    code = source_digest()
    return [Job(c, benchmark, s, p, job_seed(seed, c.name, s.name, p.stem),
                tuple(sorted(job_content(c, s.domain, p, code).items())))
            for s in suites for p in s.problems for c in configs]


# ---------------------------------------------------------------------------------- one job
def _session_members(sid: int) -> list[int]:
    """PIDs of every live process in session ``sid`` (Linux /proc); zombies (state Z: dead, only
    waiting to be reaped) and dead ones (X) are not live."""
    pids = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat", "rb") as f:
                stat = f.read().decode(errors="replace")
        except OSError:
            continue
        fields = stat[stat.rfind(")") + 2:].split()  # after "pid (comm) "
        if len(fields) > 3 and int(fields[3]) == sid and fields[0] not in ("Z", "X"):
            pids.append(int(entry))
    return pids


KILL_WAIT = 10.0  # seconds kill_session waits for a killed session to be gone


def kill_session(sid: int, wait: float = KILL_WAIT) -> None:
    """SIGKILL a job's worker and everything it started (each FD call has its own group, same
    session), and return only once none of them is alive, or after ``wait`` seconds (logged).

    A SIGKILLed process lives on until the kernel has torn it down (a translator holding
    gigabytes takes a moment), so one sweep is not enough: sweeps repeat, which also catches a
    process forked during the previous one."""
    if not os.path.isdir("/proc"):
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(sid, signal.SIGKILL)
        return
    end = time.monotonic() + wait
    while True:
        members = _session_members(sid)
        if not members:
            return
        if time.monotonic() > end:
            log.warning("session %d: %d process(es) still alive %.0fs after SIGKILL: %s", sid, len(members),
                        wait, members[:10])
            return
        for pid in members:
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.kill(pid, signal.SIGKILL)
        time.sleep(0.05)


def _worker_env(seed: int, tmp: str) -> dict[str, str]:
    env = dict(os.environ)
    env.update({v: "1" for v in THREAD_VARS})
    env.update({"PYTHONHASHSEED": str(seed), "TMPDIR": tmp, "PYTHONUNBUFFERED": "1"})
    # the worker must import this very package, also when it is run from a source tree
    root = str(Path(__file__).resolve().parents[2])
    env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return env


def phase_deadline(phase_file: str, started: float, limit: float, setup: float = SETUP_SECONDS) -> tuple[str, float]:
    """The phase the worker says it is in (the file it rewrites, :func:`~.worker.enter_phase`), and
    the monotonic time it must leave that phase by: ``limit`` seconds from the start of the timed
    call, ``setup`` seconds for reading the problem before it and for checking the plan after it.
    The worker and the runner share the system's monotonic clock."""
    try:
        name, _, at = Path(phase_file).read_text().partition(" ")
        since = float(at)
    except (OSError, ValueError):
        return "setup", started + setup
    return name, since + (limit if name == "solve" else setup)


def _wait(proc: subprocess.Popen, deadline: Callable[[], tuple[str, float]],
          stop: threading.Event | None) -> tuple[Status | None, str]:
    """(None, phase) when the worker exits by itself; (HARD_LIMIT, phase) past the deadline of the
    phase it is in; (INTERRUPTED, phase) on ``stop``."""
    while True:
        try:
            proc.wait(timeout=0.2)
            return None, ""
        except subprocess.TimeoutExpired:
            phase, until = deadline()
            if time.monotonic() > until:
                return HARD_LIMIT, phase
            if stop is not None and stop.is_set():
                return INTERRUPTED, phase


def _hard_limit_text(phase: str, wall: float, limit: float, timeout: float, grace: float) -> str:
    if phase == "solve":
        return (f"killed after {wall:.1f}s: the solve call ran past the hard limit of {limit:.0f}s "
                f"(timeout {timeout:g}s + grace {grace:g}s, counted from the call's start)")
    what = "checking the plan" if phase == "check" else "reading the problem"
    return f"killed after {wall:.1f}s: {what} took more than {SETUP_SECONDS:.0f}s"


def run_job(job: dict[str, Any], grace: float = DEFAULT_GRACE, cpu: int | None = None,
            stop: threading.Event | None = None) -> dict[str, Any]:
    """Run one job (its :meth:`Job.to_json`) in a fresh process; returns its row.

    A plain function of JSON values, so a Dask worker can run it as well as a local thread.
    """
    spec = ConfigSpec.from_json(job["config"])
    row: dict[str, Any] = {k: job.get(k, "") for k in ("benchmark", "suite", "suite_label", "group", "level",
                                                        "timeout", "seed")}
    row.update({"problem": Path(job["problem"]).stem, "config": spec.name, "config_label": spec.label,
                "engine": spec.engine if spec.engine != "up" else f"up:{spec.up_name}",
                "fingerprint": spec.fingerprint(), "content": job.get("content", {}),
                "content_key": job.get("content_key", ""),
                "code_version": job.get("content", {}).get("code", "")})
    if cpu is not None:
        row["cpu"] = cpu  # the core a pinned run had: configurations side by side may differ by it
    limit = float(job["timeout"]) + grace
    tmp = tempfile.mkdtemp(prefix="llmflax-bench-")
    REAPER.add_dir(tmp)
    try:
        job_file, result_file, err_file, phase_file = (
            os.path.join(tmp, n) for n in ("job.json", "result.json", "stderr.txt", "phase.txt"))
        Path(job_file).write_text(json.dumps({**job, "phase_file": phase_file}))
        t0 = time.monotonic()
        with open(err_file, "wb") as err:
            proc = subprocess.Popen([sys.executable, "-m", "up_llmflax.bench.worker", job_file, result_file],
                                    stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=err,
                                    env=_worker_env(int(job.get("seed", 0)), tmp), start_new_session=True)
            REAPER.add_group(proc.pid)  # the worker's session leader: killed even if this runner is
            if cpu is not None and hasattr(os, "sched_setaffinity"):
                try:
                    os.sched_setaffinity(proc.pid, {cpu})
                except OSError as exc:
                    log.warning("cannot pin the worker to CPU %d: %s", cpu, exc)
            try:
                outcome, phase = _wait(proc, lambda: phase_deadline(phase_file, t0, limit), stop)
            finally:
                kill_session(proc.pid)  # also after a normal exit: nothing the worker started may outlive it
                proc.wait()
                REAPER.drop_group(proc.pid)
        row["wall_seconds"] = round(time.monotonic() - t0, 3)
        if outcome is not None:
            row.update({"status": outcome, "solved": False, "seconds": row["wall_seconds"],
                        "error": (_hard_limit_text(phase, row["wall_seconds"], limit, float(job["timeout"]), grace)
                                  if outcome == HARD_LIMIT else "the run was interrupted")})
            return row
        if not os.path.exists(result_file):
            tail = Path(err_file).read_text(errors="replace")[-1500:].strip()
            row.update({"status": ERROR, "solved": False, "seconds": row["wall_seconds"],
                        "error": f"the worker exited with code {proc.returncode} without a result: {tail}"})
            return row
        result = json.loads(Path(result_file).read_text())
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
        REAPER.drop_dir(tmp)
    row.update({k: v for k, v in result.items() if k in FIELDS})
    if "seconds" in row:
        row["seconds"] = round(float(row["seconds"]), 3)
    row["solved"] = row.get("status") == "solved"
    return row


# ---------------------------------------------------------------------------------- results
class Results:
    """``rows.jsonl`` in an output folder: read back on start, appended to row by row.

    ``writer=True`` takes an exclusive lock on the folder (``.lock``) until :meth:`close`, so two
    runs cannot write the same results file; a second one gets a :class:`BenchError`.
    """

    def __init__(self, folder: str | Path, writer: bool = True):
        self.folder = Path(folder)
        self.path = self.folder / "rows.jsonl"
        self.rows: list[dict[str, Any]] = []
        self._lock = threading.Lock()
        self._lock_file = None
        if writer:
            self.folder.mkdir(parents=True, exist_ok=True)
            self._take_lock()
        if self.path.exists():
            self._load()

    def _take_lock(self) -> None:
        f = open(self.folder / ".lock", "a")  # noqa: SIM115 - held open until close()
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            f.close()
            raise BenchError(f"{self.folder}: another llmflax bench run is writing these results; "
                             "wait for it or choose another --output") from None
        self._lock_file = f

    def close(self) -> None:
        if self._lock_file is not None:
            self._lock_file.close()  # closing releases the lock
            self._lock_file = None

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _load(self) -> None:
        lines = self.path.read_text().splitlines()
        bad = []
        for n, line in enumerate(lines, 1):
            if not line.strip():
                continue
            try:
                row = json.loads(line)
                row_key(row)
            except (ValueError, KeyError, TypeError):
                bad.append(n)
                continue
            self.rows.append(row)
        if bad and self._lock_file is None:
            log.warning("%s: %d unreadable line(s) (%s) left out", self.path, len(bad), ", ".join(map(str, bad[:5])))
        elif bad:
            # a line cut by a crash is the job that was in flight: it runs again; the text is kept aside
            keep = self.folder / "rows.jsonl.unreadable"
            with open(keep, "a") as f:
                for n in bad:
                    f.write(lines[n - 1] + "\n")
            log.warning("%s: %d unreadable line(s) (%s) moved to %s; those jobs run again",
                        self.path, len(bad), ", ".join(map(str, bad[:5])), keep.name)
            self.path.write_text("".join(json.dumps(r) + "\n" for r in self.rows))

    def done(self, rerun: Iterable[str] = ()) -> set[tuple]:
        """Keys whose latest row counts as done: not interrupted, and not of a status in ``rerun``."""
        skip = {INTERRUPTED, *rerun}
        return {k for k, r in self._last().items() if r.get("status") not in skip}

    def _last(self) -> dict[tuple, dict[str, Any]]:
        last: dict[tuple, dict] = {}
        for r in self.rows:
            if r.get("status") != INTERRUPTED:
                last[row_key(r)] = r
        return last

    def append(self, row: dict[str, Any]) -> None:
        row = dict(row, finished=datetime.now(UTC).isoformat(timespec="seconds"))
        with self._lock:
            with open(self.path, "a") as f:
                f.write(json.dumps(row, default=str) + "\n")
                f.flush()
                os.fsync(f.fileno())
            self.rows.append(row)

    def latest_named(self, jobs: Sequence[Job]) -> list[dict[str, Any]]:
        """The last row of each job *as named* (whatever its contents): what ``--report-only``
        shows; the report lists the code and artifacts behind them."""
        last: dict[tuple, dict] = {}
        for r in self.rows:
            if r.get("status") != INTERRUPTED:
                last[base_key(r)] = r
        return [last[j.base_key()] for j in jobs if j.base_key() in last]

    def reruns(self, keys: Iterable[tuple]) -> int:
        """Rows superseded by a rerun of the same job (same contents), among ``keys``."""
        wanted = set(keys)
        seen: dict[tuple, int] = {}
        for r in self.rows:
            k = row_key(r)
            if k in wanted and r.get("status") != INTERRUPTED:
                seen[k] = seen.get(k, 0) + 1
        return sum(n - 1 for n in seen.values())

    def latest(self, keys: Iterable[tuple] | None = None) -> list[dict[str, Any]]:
        """One row per key (the last written), optionally only for ``keys``, in file order."""
        last = self._last()
        if keys is None:
            return list(last.values())
        return [last[k] for k in keys if k in last]


# ---------------------------------------------------------------------------------- many jobs
def _progress(total: int, enabled: bool):
    return tqdm(total=total, unit="run", desc="bench", file=sys.stderr, disable=not enabled or total == 0,
                dynamic_ncols=True, smoothing=0.1)


def _describe(row: dict[str, Any]) -> str:
    t = row.get("seconds")
    return f"{row['config']} {row['suite']}/{row['problem']}: {row['status']}" + (f" {t:.1f}s" if t else "")


def run_all(jobs: Sequence[Job], results: Results, *, workers: int = 1, scheduler: Any = None,
            grace: float = DEFAULT_GRACE, pin: bool = False, progress: bool = True,
            rerun: Iterable[str] = (), on_row: Callable[[dict], None] | None = None,
            run_id: str = "") -> list[dict[str, Any]]:
    """Run the jobs not yet in ``results``; returns the rows of all ``jobs`` (old and new).

    ``rerun``: statuses whose jobs run again, ``error`` and ``hard-limit`` only (a rerun of a
    timeout would give a configuration a second try); the new row supersedes the old one, which
    stays in the file and is counted in the report.

    ``scheduler``: a Dask scheduler address (``tcp://host:8786``) or a ``distributed`` cluster
    object; then Dask's workers run the jobs (each still in its own process, with the hard
    limit) and ``workers`` is ignored.
    """
    bad = sorted(set(rerun) - set(RERUNNABLE))
    if bad:
        raise BenchError(f"--rerun: only {', '.join(RERUNNABLE)} may run again, not {', '.join(bad)} (a second "
                         "try at a problem a configuration failed on would favour it)")
    done = results.done(rerun)
    todo = [j for j in jobs if j.key() not in done]
    if len(todo) < len(jobs):
        log.info("resuming: %d of %d runs already in %s", len(jobs) - len(todo), len(jobs), results.path)
    bar = _progress(len(todo), progress)
    code = source_digest()
    commit = git_commit()

    def finished(row: dict[str, Any]) -> None:
        row["commit"] = commit
        row["run"] = run_id
        results.append(row)
        bar.set_postfix_str(_describe(row), refresh=False)
        bar.update(1)
        log.debug("%s", _describe(row))
        if on_row:
            on_row(row)

    try:
        if scheduler is not None:
            _run_dask(todo, scheduler, grace, finished)
        else:
            _run_local(todo, max(1, int(workers)), grace, pin, finished)
    finally:
        bar.close()
    if source_digest() != code:
        log.warning("the package's source changed during the run (%s -> %s): rows finished after the change "
                    "ran other code than their key says; run again to measure one version", code, source_digest())
    return results.latest([j.key() for j in jobs])


def usable_cpus() -> list[int]:
    """The CPUs this process may run on."""
    if hasattr(os, "sched_getaffinity"):
        return sorted(os.sched_getaffinity(0))
    return list(range(os.cpu_count() or 1))


def _run_local(todo: Sequence[Job], workers: int, grace: float, pin: bool, finished) -> None:
    stop = threading.Event()
    slots: Queue[int] = Queue()
    cpus = usable_cpus()
    if pin and workers > len(cpus):
        log.warning("%d workers on %d CPUs: pinned workers share CPUs and times grow", workers, len(cpus))
    for i in range(workers):
        slots.put(i)

    def one(job: Job) -> dict[str, Any]:
        slot = slots.get()
        try:
            return run_job(job.to_json(), grace, cpus[slot % len(cpus)] if pin else None, stop)
        finally:
            slots.put(slot)

    pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="bench")
    futures = []
    try:
        futures = [pool.submit(one, j) for j in todo]
        for fut in as_completed(futures):
            row = fut.result()
            if row["status"] != INTERRUPTED:
                finished(row)
    except BaseException:
        stop.set()  # Ctrl-C: running jobs kill their sessions, queued ones do not start
        for f in futures:
            f.cancel()
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _run_dask(todo: Sequence[Job], scheduler: Any, grace: float, finished) -> None:
    try:
        from distributed import Client
        from distributed import as_completed as dask_completed
    except ImportError as exc:
        raise BenchError("--scheduler needs Dask: pip install 'up-llmflax[bench]'") from exc
    try:
        client = Client(scheduler, timeout="20s")
    except (OSError, TimeoutError) as exc:
        raise BenchError(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from exc
    futures = []
    try:
        futures = [client.submit(run_job, j.to_json(), grace, pure=False,
                                 key=f"llmflax-bench-{j.config.name}-{j.suite.name}-{j.problem.stem}-{i}")
                   for i, j in enumerate(todo)]
        for fut in dask_completed(futures):
            finished(fut.result())
    except BaseException:
        if futures:
            client.cancel(futures)
        raise
    finally:
        client.close()
