"""One registry per extension point, open to other packages through Python entry points.

A :class:`Registry` maps a name to a factory.  Ours are given as ``"module:attribute"`` strings
and imported on first use, so listing the choices (for a CLI's help text) imports nothing heavy.
Other packages add theirs in their own ``pyproject.toml``::

    [project.entry-points."llmflax.scorers"]
    my-scorer = "my_package.scoring:MyScorer"

and ``OneshotPlanner(name="llmflax", params={"scorer": "my-scorer"})`` finds it.  The groups are
``llmflax.<kind>`` for the kinds in :data:`GROUPS`.  A plug-in may not take a built-in name (it
is ignored, with a warning), and one that fails to import is an error naming its distribution.
"""

from __future__ import annotations

import importlib
import logging
import threading
from collections.abc import Callable, Mapping
from importlib.metadata import entry_points
from typing import Any

from .errors import ConfigError, LLMFlaxError

log = logging.getLogger(__name__)

#: the extension points; each registry reads the entry-point group ``llmflax.<kind>``
GROUPS = ("scorers", "rule_sources", "planners", "recovery", "llm_backends", "bench_configs", "generators")


def _load(spec: str) -> Any:
    module, _, attr = spec.partition(":")
    obj = importlib.import_module(module)
    for part in attr.split(".") if attr else ():
        obj = getattr(obj, part)
    return obj


class Registry:
    """Name -> factory for one extension point (see the module docstring)."""

    def __init__(self, kind: str, builtins: Mapping[str, str | Callable[..., Any]], *, what: str,
                 error: type[LLMFlaxError] = ConfigError):
        if kind not in GROUPS:
            raise ValueError(f"unknown extension point {kind!r}")
        self.kind, self.what, self.error = kind, what, error
        self.group = f"llmflax.{kind}"
        self._specs: dict[str, str | Callable[..., Any]] = dict(builtins)
        self._builtin = frozenset(builtins)
        self._loaded: dict[str, Callable[..., Any]] = {}
        self._plugins_read = False
        self._lock = threading.Lock()

    def _read_plugins(self) -> None:
        with self._lock:
            if self._plugins_read:
                return
            self._plugins_read = True
            for ep in entry_points(group=self.group):
                dist = getattr(ep.dist, "name", "?") if ep.dist is not None else "?"
                if ep.name in self._builtin:
                    log.warning("%s %r from the package %s is ignored: the name is taken by a built-in one",
                                self.what, ep.name, dist)
                    continue
                self._specs.setdefault(ep.name, ep)

    def names(self) -> list[str]:
        """Every registered name, built-ins first."""
        self._read_plugins()
        return [*(n for n in self._specs if n in self._builtin), *sorted(n for n in self._specs if n not in self._builtin)]

    def __contains__(self, name: object) -> bool:
        self._read_plugins()
        return name in self._specs

    def register(self, name: str, factory: str | Callable[..., Any]) -> None:
        """Add a factory at run time (tests, notebooks); a taken name is refused."""
        self._read_plugins()
        if name in self._specs:
            raise self.error(f"{self.what} {name!r} is already registered")
        self._specs[name] = factory

    def unregister(self, name: str) -> None:
        if name in self._builtin:
            raise self.error(f"{self.what} {name!r} is built in and cannot be removed")
        self._specs.pop(name, None)
        self._loaded.pop(name, None)

    def get(self, name: str) -> Callable[..., Any]:
        """The factory registered as ``name``; the error lists the choices."""
        self._read_plugins()
        if name in self._loaded:
            return self._loaded[name]
        if name not in self._specs:
            raise self.error(f"unknown {self.what} {name!r}; choose one of: {', '.join(self.names())}")
        spec = self._specs[name]
        try:
            if isinstance(spec, str):
                factory = _load(spec)
            elif hasattr(spec, "load") and hasattr(spec, "group"):  # an entry point
                factory = spec.load()
            else:
                factory = spec
        except Exception as exc:  # noqa: BLE001 - a plug-in's import can fail in any way
            origin = getattr(getattr(spec, "dist", None), "name", None)
            where = f" (from the package {origin}, entry point group {self.group})" if origin else ""
            raise self.error(f"{self.what} {name!r} cannot be loaded{where}: {type(exc).__name__}: {exc}") from exc
        self._loaded[name] = factory
        return factory

    def create(self, name: str, /, **options: Any) -> Any:
        return self.get(name)(**options)
