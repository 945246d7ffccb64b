#!/usr/bin/env bash
# One-command setup: a virtual environment in .venv with everything installed, then a solve of a
# shipped MazeNamo problem with the default configuration (Flax loop, shipped manual rules,
# no LLM server, no GPU).
set -euo pipefail
cd "$(dirname "$0")"
PYTHON=${PYTHON:-python3}
[ -x .venv/bin/python ] || "$PYTHON" -m venv .venv
.venv/bin/python -m pip install --quiet --upgrade pip
# torch first, pinned: this is the CPU build; an unpinned torch would pull a multi-GB CUDA build.
.venv/bin/python -m pip install --quiet "torch==2.13.0"
.venv/bin/python -m pip install --quiet -e ".[test]"
echo "== solving domains/mazenamo/problems/10x10_easy_problem_0.pddl (timeout 10 s)"
.venv/bin/llmflax solve domains/mazenamo/domain.pddl domains/mazenamo/problems/10x10_easy_problem_0.pddl --timeout 10 -v
