"""Pull one JSON object out of a model's answer.

Models wrap JSON in code fences, put prose before or after it, or emit several candidates.  The
first balanced ``{...}`` that parses wins (string literals are respected while balancing).  Keys
repeated inside one object are kept, renamed ``key#2``, ``key#3`` ..., so that the validator can
count them as duplicates instead of ``json.loads`` silently keeping the last one.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from typing import Any

import jsonschema

_FENCE = re.compile(r"```(?:json|JSON)?\s*\n?(.*?)```", re.S)


@dataclass
class Extracted:
    data: Any | None
    error: str | None = None
    notes: list[str] = field(default_factory=list)


def _keep_duplicates(pairs):
    out: dict[str, Any] = {}
    for key, value in pairs:
        name, n = key, 1
        while name in out:
            n += 1
            name = f"{key}#{n}"
        out[name] = value
    return out


def _loads(text: str) -> Any:
    return json.loads(text, object_pairs_hook=_keep_duplicates)


def _outside_strings(text: str, start: int = 0):
    """``(index, char)`` for every character of ``text`` from ``start`` that is not inside a JSON
    string literal (escapes respected): the structure the scanners below look at."""
    in_str, esc = False, False
    for j in range(start, len(text)):
        ch = text[j]
        if in_str:
            if esc:
                esc = False
            elif ch == "\\":
                esc = True
            elif ch == '"':
                in_str = False
        elif ch == '"':
            in_str = True
        else:
            yield j, ch


def _balanced_objects(text: str):
    """Every substring that is a brace-balanced ``{...}``, outermost first, in order."""
    i = 0
    while True:
        start = text.find("{", i)
        if start < 0:
            return
        depth = 0
        for j, ch in _outside_strings(text, start):
            if ch == "{":
                depth += 1
            elif ch == "}":
                depth -= 1
                if depth == 0:
                    yield text[start:j + 1]
                    break
        else:
            yield text[start:]  # unbalanced tail: let the parser say what is wrong, then try later braces
        i = start + 1


def _unbalanced(chunk: str) -> bool:
    return chunk.count("{") > chunk.count("}")


def repair_truncated(chunk: str) -> tuple[Any, int] | None:
    """An answer cut off mid-object (token limit): keep its complete top-level members.

    Returns the object made of the members before the last top-level comma that parses, and how
    many characters were dropped; None when nothing complete is left.
    """
    depth, commas = 0, []
    for j, ch in _outside_strings(chunk):
        if ch in "{[":
            depth += 1
        elif ch in "}]":
            depth -= 1
        elif ch == "," and depth == 1:
            commas.append(j)
    for cut in reversed(commas):
        try:
            data = _loads(chunk[:cut] + "}")
        except ValueError:
            continue
        if isinstance(data, dict) and data:
            return data, len(chunk) - cut
    return None


def extract_json(text: str) -> Extracted:
    """The first JSON object in ``text``, or why there is none."""
    notes: list[str] = []
    stripped = text.strip()
    try:
        data = _loads(stripped)
        if isinstance(data, dict):
            return Extracted(data)
    except ValueError:
        pass
    candidates = [m.group(1) for m in _FENCE.finditer(text)]
    if candidates:
        notes.append("took the JSON from a code fence")
    first_error = None
    for source in (*candidates, text):
        for chunk in _balanced_objects(source):
            try:
                data = _loads(chunk)
            except ValueError as exc:
                first_error = first_error or f"{exc.msg} (at character {exc.pos} of the JSON object)"
                repaired = repair_truncated(chunk) if chunk is not None and _unbalanced(chunk) else None
                if repaired is not None:
                    data, dropped = repaired
                    notes.append(f"the answer was cut off: kept its {len(data)} complete top-level entries, "
                                 f"dropped the last {dropped} characters")
                    return Extracted(data, notes=notes)
                continue
            if isinstance(data, dict):
                if chunk.strip() != stripped and source is text:
                    notes.append("ignored text around the JSON object")
                return Extracted(data, notes=notes)
    if first_error:
        return Extracted(None, f"the answer's JSON object does not parse: {first_error}", notes)
    if stripped.startswith("["):
        return Extracted(None, "the answer is a JSON list; answer with one JSON object mapping names to rules", notes)
    return Extracted(None, "the answer contains no JSON object", notes)


def _path(parts) -> str:
    out = "$"
    for p in parts:
        out += f"[{p}]" if isinstance(p, int) else f".{p}"
    return out


def schema_issues(data: Any, schema: Any, limit: int = 5) -> list[str]:
    """What is wrong with ``data`` against the JSON ``schema``: ``"$.path: message"`` lines, at most
    ``limit`` of them (the last line counts the rest); empty when it matches.

    Servers fail open: one may accept a schema with HTTP 200 and not enforce it, so every answer
    is checked here, whatever the server promised.  Long messages (an enum of 500 object names)
    are cut.  A schema that is itself invalid gives one line saying so instead of an exception.
    """
    try:
        validator_cls = jsonschema.validators.validator_for(schema, default=jsonschema.Draft202012Validator)
        validator_cls.check_schema(schema)
        errors = sorted(validator_cls(schema).iter_errors(data), key=lambda e: (list(map(str, e.absolute_path)),
                                                                                e.message))
    except jsonschema.exceptions.SchemaError as exc:
        return [f"the schema itself is invalid, so the answer could not be checked: {exc.message[:200]}"]
    lines = []
    for err in errors[:limit]:
        message = err.message if len(err.message) <= 200 else err.message[:197] + "..."
        lines.append(f"{_path(err.absolute_path)}: {message}")
    if len(errors) > limit:
        lines.append(f"... and {len(errors) - limit} more")
    return lines
