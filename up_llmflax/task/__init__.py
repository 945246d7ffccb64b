"""The task model and its I/O (floor 1).

* :mod:`.model` — :class:`Task`, the compact immutable view of a typed STRIPS problem;
* :mod:`.from_up` / :mod:`.from_pddl` — a Task from a unified-planning problem or from PDDL files;
* :mod:`.to_pddl` — a Task (or a sub-task) as PDDL text, in milliseconds;
* :mod:`.validate` — a plan checked by simulation against a Task;
* :mod:`.graph` — the object graph of the initial state and breadth-first distances in it;
* :mod:`.text` — a Task as compact text for a language model.
"""

from .model import (EQUALITY, ROOT_TYPE, ActionSchema, Fact, Literal, NameTable, Task, canonical_name, is_subtype,
                    predicates_fingerprint, type_ancestors)

__all__ = ["ActionSchema", "EQUALITY", "Fact", "Literal", "NameTable", "ROOT_TYPE", "Task", "canonical_name",
           "is_subtype", "predicates_fingerprint", "type_ancestors"]
