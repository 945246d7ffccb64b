"""Relaxation and complementary rules (floor 1): the model, rule files, application, rules in words.

* :mod:`.model` — :class:`RelaxationRule`, :class:`ComplementaryRule`, :class:`RuleSet`;
* :mod:`.artifact` — read, check and write rule files (versioned artifacts and plain Flax JSON);
* :mod:`.apply` — relaxation and complementary expansion on a task, as ``DESIGN.md`` specifies;
* :mod:`.describe` — rules in words.
"""

from .artifact import (RuleIssue, artifact_from_flax, check_rules, load_rules, rule_issues, rules_from_json,
                       save_artifact)
from .model import EMPTY_RULES, ComplementaryRule, RelaxationRule, RuleSet

__all__ = ["EMPTY_RULES", "ComplementaryRule", "RelaxationRule", "RuleIssue", "RuleSet", "artifact_from_flax",
           "check_rules", "load_rules", "rule_issues", "rules_from_json", "save_artifact"]
