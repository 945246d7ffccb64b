"""The prompts of Stage 1, versioned.

Each rule type has one prompt with the five parts of the LLM-Flax paper: (1) the rule type's
purpose, (2) the exact JSON shape with the meaning of each field, (3) the demand that every index
be an integer, never a string, (4) a correct worked example and (5) a wrong example showing the
string-index mistake; then the domain's predicates and the full domain text.  The worked examples
use a small made-up domain (doors in a grid, packages in trucks), not a benchmark domain, so
that the model is not handed the answer.

:func:`prompt_id` names the exact text: ``<kind>/v<version>-<hash of the templates>``.  It goes
into the artifact's provenance, so two artifacts made with different prompt texts never look
alike.  Changing any template changes the id; bump :data:`PROMPT_VERSION` with a reason.
"""

from __future__ import annotations

import hashlib
from typing import Mapping

from up_llmflax.llm import Message

PROMPT_VERSION = 1

SYSTEM = ("You are an expert in AI planning and PDDL. You answer with one JSON object and nothing else: "
          "no explanation, no code fences.")

_RELAXATION = """\
TASK: write RELAXATION RULES for the PDDL domain below.

PURPOSE. A planner first solves a simplified copy of a problem in which some objects are removed,
to get a rough plan quickly. A relaxation rule says which objects may be removed and how to patch
the state so the rest still makes sense: e.g. an obstacle that the robot could clear out of the
way anyway can be deleted, and the cell it occupied marked free. Remove only objects whose
removal makes the problem easier without making it meaningless; never remove objects that are
needed to reach the goal.

JSON SHAPE. Answer with one JSON object mapping rule names ("rule0", "rule1", ...) to rules:
{{"rule0": {{
   "precond":        {{"<predicate>": [<int>, ...]}},   literals that must hold; binds variables x0, x1, ...
   "pre_compute":    {{"<binary predicate>": [<int i>, <int j>]}},   bind x_j to the object o with <predicate>(x_i, o)
   "delete_objects": [<int>, ...],                    variables whose objects are removed
   "delete_effects": {{"<predicate>": [<int>, ...]}},   literals to make false
   "add_effects":    {{"<predicate>": [<int>, ...]}}    literals to make true
}}}}
Every number is a VARIABLE INDEX: 0 means x0, 1 means x1. A list has one index per argument of the
predicate, in the predicate's argument order. Every variable used in delete_objects,
delete_effects or add_effects must be bound by precond or pre_compute. Use only predicates
declared in the domain, spelled exactly as declared.

IMPORTANT: every index is a JSON INTEGER such as 0 or 1. Never write "0" or "x0" or 0.0.

CORRECT EXAMPLE (a different domain, with predicates (door ?d) (at ?d ?c) (unlocked ?d) (free ?c)):
{{"rule0": {{"precond": {{"unlocked": [0]}}, "pre_compute": {{"at": [0, 1]}}, "delete_objects": [0],
            "delete_effects": {{"unlocked": [0], "at": [0, 1]}}, "add_effects": {{"free": [1]}}}}}}
It reads: for every unlocked door x0 at cell x1, remove x0 and mark x1 free.

WRONG EXAMPLE (indices written as strings; this is rejected):
{{"rule0": {{"precond": {{"unlocked": ["0"]}}, "pre_compute": {{"at": ["0", "1"]}}, "delete_objects": ["0"],
            "delete_effects": {{"unlocked": ["0"]}}, "add_effects": {{"free": ["1"]}}}}}}

THE DOMAIN'S PREDICATES (name: argument types):
{predicates}

THE DOMAIN:
{domain}

Answer with the JSON object of relaxation rules only."""

_COMPLEMENTARY = """\
TASK: write COMPLEMENTARY RULES for the PDDL domain below.

PURPOSE. A planner keeps only some objects of a problem. A complementary rule says which objects
must come along with an object that is kept, so the small problem stays consistent: e.g. a
package that is kept brings the truck it is in, and a truck that is kept brings its packages.
Write rules only for relations that really tie objects together; each rule makes the small
problem larger.

JSON SHAPE. Answer with one JSON object mapping a predicate name to a rule:
{{"<predicate>": {{"cond": [[<int>, ...], ...], "cmpl": [[<int>, ...], ...]}}}}
The numbers are ARGUMENT POSITIONS of that predicate (0 = first argument, 1 = second). cond and
cmpl have the same number of entries and pair up: for every fact of the predicate in the state,
if the objects at the positions cond[k] are kept, the objects at the positions cmpl[k] are added.
With a single pair whose cond equals cmpl, e.g. {{"cond": [[0]], "cmpl": [[0]]}}, the objects at
that position are always kept. Positions must be smaller than the predicate's number of
arguments. Use only predicates declared in the domain, spelled exactly as declared, one entry per
predicate.

IMPORTANT: every position is a JSON INTEGER such as 0 or 1. Never write "0" or 0.0.

CORRECT EXAMPLE (a different domain, with the predicate (in ?package ?truck)):
{{"in": {{"cond": [[0], [1]], "cmpl": [[1], [0]]}}}}
It reads: a kept package brings the truck it is in; a kept truck brings the packages in it.

WRONG EXAMPLE (positions written as strings; this is rejected):
{{"in": {{"cond": [["0"], ["1"]], "cmpl": [["1"], ["0"]]}}}}

THE DOMAIN'S PREDICATES (name: argument types):
{predicates}

THE DOMAIN:
{domain}

Answer with the JSON object of complementary rules only."""

_CORRECTION = """\
Your answer has these problems:
{errors}

Write the whole JSON object again with every problem fixed. Indices are JSON integers such as 0,
never strings. Answer with the JSON object only."""

TEMPLATES = {"relaxation": _RELAXATION, "complementary": _COMPLEMENTARY}


def prompt_id(kind: str) -> str:
    digest = hashlib.sha256("\0".join((SYSTEM, TEMPLATES[kind], _CORRECTION)).encode()).hexdigest()[:12]
    return f"{kind}/v{PROMPT_VERSION}-{digest}"


def predicate_lines(signatures: Mapping[str, tuple[str, ...]]) -> str:
    return "\n".join(f"  {name}: {', '.join(types) if types else '(no arguments)'}"
                     for name, types in sorted(signatures.items()))


def build_messages(kind: str, domain_text: str, signatures: Mapping[str, tuple[str, ...]]) -> list[Message]:
    """The opening messages for rule type ``kind`` (``relaxation`` or ``complementary``)."""
    if kind not in TEMPLATES:
        raise ValueError(f"kind must be one of {sorted(TEMPLATES)}, got {kind!r}")
    user = TEMPLATES[kind].format(predicates=predicate_lines(signatures), domain=domain_text.strip())
    return [Message("system", SYSTEM), Message("user", user)]


def correction_message(errors: list[str]) -> Message:
    return Message("user", _CORRECTION.format(errors="\n".join(f"- {e}" for e in errors)))


MAX_RULES = 8


def answer_schema(kind: str, arities: Mapping[str, int] | None = None, max_rules: int = MAX_RULES) -> dict:
    """The JSON schema handed to constrained decoding (Ollama ``format``, llama.cpp grammar).

    With ``arities`` (predicate -> number of arguments) the schema is specific to the domain:
    literal keys can only be the domain's predicates and every index list has exactly the
    predicate's arity, so a grammar-constrained model cannot misspell a predicate or get an arity
    wrong.  Relaxation answers hold ``rule0`` and at most :data:`MAX_RULES` rules, which also
    bounds the answer's length (``max_rules`` of them).  Without ``arities`` it is the generic
    rule schema.
    """
    if kind not in TEMPLATES:
        raise ValueError(f"kind must be one of {sorted(TEMPLATES)}, got {kind!r}")
    idx = {"type": "array", "items": {"type": "integer", "minimum": 0}}

    def fixed(n: int) -> dict:
        return {**idx, "minItems": n, "maxItems": n}

    if arities:
        lits = {"type": "object", "properties": {p: fixed(n) for p, n in sorted(arities.items())},
                "additionalProperties": False}
        binary = {p: fixed(2) for p, n in sorted(arities.items()) if n == 2}
        pre_compute = {"type": "object", "properties": binary, "additionalProperties": False}
    else:
        lits = {"type": "object", "additionalProperties": idx}
        pre_compute = {"type": "object", "additionalProperties": fixed(2)}
    if kind == "relaxation":
        rule = {"type": "object", "required": ["precond", "pre_compute", "delete_objects", "delete_effects",
                                                "add_effects"],
                "properties": {"precond": lits, "pre_compute": pre_compute, "delete_objects": idx,
                               "delete_effects": lits, "add_effects": lits},
                "additionalProperties": False}
        return {"type": "object", "required": ["rule0"],
                "properties": {f"rule{i}": rule for i in range(max(1, max_rules))}, "additionalProperties": False}
    def comp(n: int | None) -> dict:
        pos = {"type": "integer", "minimum": 0, **({"enum": list(range(n))} if n else {})}
        positions = {"type": "array", "minItems": 1, "items": {"type": "array", "items": pos, "minItems": 1}}
        return {"type": "object", "required": ["cond", "cmpl"], "properties": {"cond": positions, "cmpl": positions},
                "additionalProperties": False}

    if arities:  # positions are limited to each predicate's arguments
        return {"type": "object", "properties": {p: comp(n) for p, n in sorted(arities.items()) if n >= 1},
                "additionalProperties": False}
    return {"type": "object", "additionalProperties": comp(None)}
