"""What every command shares: the parser class, option spellings, logging, exit codes, signals.

Exit codes (the README's table):

===  =======================================================================================
0    done: a plan, an artifact, every rule file valid, every problem written, ...
1    bad input or a failure; the message names the file, field or value
2    no result: no plan within the time (``solve``), no valid rules (``rules generate``), fewer
     problems than asked for (``gen-problems``)
3    ``solve``: the full task is proven unsolvable; ``rules generate``: the model cannot be reached
64   usage error: an unknown option or a missing or malformed argument
130  interrupted (SIGINT, SIGTERM): started planner processes are killed first
===  =======================================================================================
"""

from __future__ import annotations

import argparse
import json
import logging
import signal
import sys
import threading
from collections.abc import Callable, Sequence

from ..errors import LLMFlaxError
from ..llm import BACKENDS, DEFAULT_BACKEND

EXIT_OK, EXIT_ERROR, EXIT_NO_RESULT, EXIT_UNSOLVABLE, EXIT_UNREACHABLE = 0, 1, 2, 3, 3
EXIT_USAGE, EXIT_INTERRUPTED = 64, 130

log = logging.getLogger("llmflax")


class Parser(argparse.ArgumentParser):
    """argparse with our exit code for usage errors (64, not 2, which means "no plan")."""

    def error(self, message: str):
        self.print_usage(sys.stderr)
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")


def setup_logging(verbosity: int) -> None:
    """The command line's logging: warnings by default, -v info, -vv debug, on stderr."""
    level = logging.WARNING if verbosity <= 0 else logging.INFO if verbosity == 1 else logging.DEBUG
    logging.basicConfig(level=level, format="%(asctime)s %(levelname)-7s %(name)s: %(message)s",
                        datefmt="%H:%M:%S", stream=sys.stderr, force=True)


# ----------------------------------------------------------------------------- shared options
def add_verbose(p: argparse.ArgumentParser) -> None:
    p.add_argument("-v", "--verbose", action="count", default=0, help="-v: progress and timings; -vv: debug")


def _old_spellings(p: argparse.ArgumentParser, names: Sequence[str], dest: str) -> None:
    """Earlier spellings of an option: accepted, not shown in the help."""
    if names:
        p.add_argument(*names, dest=dest, help=argparse.SUPPRESS, default=argparse.SUPPRESS)


def add_output(p: argparse.ArgumentParser, help: str, *, required: bool = False, default=None,
               old: Sequence[str] = ()) -> None:
    """``-o/--output``; ``old`` spellings (``--out``, ``--plan-file``) still work but are not shown."""
    if required and old:
        group = p.add_mutually_exclusive_group(required=True)
        group.add_argument("-o", "--output", dest="output", help=help)
        group.add_argument(*old, dest="output", help=argparse.SUPPRESS)
        return
    p.add_argument("-o", "--output", dest="output", required=required, default=default, help=help)
    _old_spellings(p, old, "output")


def add_llm_options(p: argparse.ArgumentParser, *, old: bool = False) -> None:
    """``--llm-backend``, ``--llm-model``, ``--llm-url`` (``old``: also ``--backend``, ``--model``, ``--url``)."""
    g = p.add_argument_group("language model")
    g.add_argument("--llm-backend", dest="llm_backend", default=None, metavar="|".join(BACKENDS.names()),
                   help=f"LLM backend (default {DEFAULT_BACKEND}; llama-cpp runs the embedded Gemma 3 270M in-process, "
                        "no server, weak)")
    g.add_argument("--llm-model", dest="llm_model", help="model name (ollama/openai) or .gguf path (llama-cpp)")
    g.add_argument("--llm-url", dest="llm_url",
                   help="server address (default: OLLAMA_HOST or http://127.0.0.1:11434 for ollama; "
                        "OPENAI_BASE_URL or http://127.0.0.1:8000/v1 for openai)")
    if old:
        for name in ("backend", "model", "url"):
            _old_spellings(p, [f"--{name}"], f"llm_{name}")


def llm_spec(args, **extra) -> dict:
    """The ``llm`` parameter from the shared options."""
    spec = {"backend": args.llm_backend or DEFAULT_BACKEND, **extra}
    if args.llm_model:
        spec["model"] = args.llm_model
    if args.llm_url:
        spec["url"] = args.llm_url
    return spec


# ----------------------------------------------------------------------------- running a command
class Interrupted(KeyboardInterrupt):
    """SIGTERM, raised in the main thread like Ctrl-C, so that ``finally`` blocks kill what was started."""


def run(func: Callable[[argparse.Namespace], int], args: argparse.Namespace, prog: str = "llmflax") -> int:
    """Run one command: errors of the project become one line and exit 1, Ctrl-C and SIGTERM 130."""
    def terminate(signum, frame):
        raise Interrupted(signal.Signals(signum).name)

    main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, terminate) if main else None
    try:
        return func(args)
    except LLMFlaxError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return EXIT_ERROR
    except KeyboardInterrupt as exc:
        what = str(exc) if isinstance(exc, Interrupted) else "SIGINT"
        print(f"{prog}: interrupted ({what}); started planner processes were stopped", file=sys.stderr)
        return EXIT_INTERRUPTED
    finally:
        if main:
            signal.signal(signal.SIGTERM, previous)


def key_value(text: str, error: type[LLMFlaxError]) -> tuple[str, object]:
    """A ``--param KEY=VALUE`` option: the key with dashes as underscores, the value read as JSON
    (numbers, true/false, lists), else kept as text; ``error`` names the option when there is no ``=``."""
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise error(f"--param {text!r}: expected KEY=VALUE")
    try:
        return key.replace("-", "_"), json.loads(value)
    except ValueError:
        return key.replace("-", "_"), value
