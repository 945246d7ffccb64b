"""Benchmark harness: configurations × problem suites, one process per run, paper-style tables.

* :mod:`.configs` — named configurations (``pure-fd``, ``ploi``, ``flax-manual``, ``llm-flax``, …,
  ``up:<engine>``, ``mimir``) resolved to a :class:`~.configs.ConfigSpec`; :data:`~.configs.CONFIGS`
  is their registry (entry-point group ``llmflax.bench_configs``).
* :mod:`.suites` — problem suites: a directory, or a preset such as ``mazenamo-paper``.
* :mod:`.worker` — runs one (configuration, problem) in a fresh process and checks the plan with
  unified-planning's own validator.
* :mod:`.runner` — the jobs: hard wall-clock limit per process, resumable results, ``--workers N``
  or a Dask cluster.
* :mod:`.aggregate` — success rate, mean time over solved problems, mean plan length; the
  paper's "main" and "baselines" tables in Markdown.
* :mod:`.plots` — PNG figures (headless matplotlib).
* :mod:`.experiments` — named experiments that are not configurations × suites (engine costs, the
  recovery budget designs against a slow stand-in model, :mod:`.standin_llm`).

The command is ``llmflax bench`` (:mod:`up_llmflax.cli.bench`).
"""
