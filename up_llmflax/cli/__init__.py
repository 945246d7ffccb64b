"""The one command line: ``llmflax <command>`` (floor 4).

=============================  ==============================================================
``solve``                      plan for a PDDL domain and problem (:mod:`.solve`)
``rules validate|import``      check rule files; bundle plain Flax files (:mod:`.rules`)
``rules generate|tune``        rules from a domain (Stage 1); drop rules that only cost time
``train-gnn``                  train the GNN object scorer (:mod:`.train`)
``gen-problems``               problems plain Fast Downward solves (:mod:`.problems`)
``bench``, ``plot``            benchmarks and their figures (:mod:`.bench`)
=============================  ==============================================================

Every command takes ``-v`` (counted), writes to ``-o/--output`` where it writes a file, names an
LLM with ``--llm-backend/--llm-model/--llm-url``, and exits with the codes of :mod:`.common`.
The scripts in ``tools/`` are one-line shims onto these commands.
"""

from __future__ import annotations

import sys

from . import bench, problems, rules, solve, train
from .common import Parser, run, setup_logging


def build_parser() -> Parser:
    parser = Parser(prog="llmflax", description="LLM-Flax: an object-pruning task planner and its tools")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser,
                                metavar="solve|rules|train-gnn|gen-problems|bench|plot")
    solve.add_parser(sub)
    rules.add_parser(sub)
    train.add_parser(sub)
    problems.add_parser(sub)
    bench.add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    args.argv = argv[1:]  # what the command was given (recorded by bench in its tables)
    setup_logging(args.verbose)
    return run(args.func, args)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
