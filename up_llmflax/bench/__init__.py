"""Benchmark harness: configurations × problem suites, one process per run, paper-style tables.

* :mod:`.configs` — named configurations (``pure-fd``, ``ploi``, ``flax-manual``, ``llm-flax``, …,
  ``up:<engine>``, ``mimir``) resolved to a :class:`~.configs.ConfigSpec`.
* :mod:`.suites` — problem suites: a directory, or a preset such as ``mazenamo-paper``.
* :mod:`.worker` — runs one (configuration, problem) in a fresh process and checks the plan with
  unified-planning's own validator.
* :mod:`.runner` — the jobs: hard wall-clock limit per process, resumable results, ``--workers N``
  or a Dask cluster.
* :mod:`.aggregate` — success rate, mean time over solved problems, mean plan length; the
  paper's "main" and "baselines" tables in Markdown.
* :mod:`.plots` — PNG figures (headless matplotlib).
"""

from ..errors import LLMFlaxError


class BenchError(LLMFlaxError):
    """A bad benchmark request: unknown configuration or preset, missing files, unreadable results."""
