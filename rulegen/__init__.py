"""Rule generation (floor 2): relaxation and complementary rules for a PDDL domain.

* :mod:`rulegen.prompts` — the versioned prompts (Stage 1);
* :mod:`rulegen.checks` — ValidateRules on model answers, dedup and the predicate filter;
* :mod:`rulegen.generate` — the self-correction loop and the artifact;
* :mod:`rulegen.analytic` — rules from the action schemas alone, no model, and the critic;
* :mod:`rulegen.tune` — rule tuning's analysis (ablation variants, decision, tuned artifact).

:data:`RULE_SOURCES` is the registry of rule sources (entry-point group ``llmflax.rule_sources``):
``analytic`` and ``llm``, each a function ``(domain_file, **options) -> RuleSet`` with its report.
The language-model clients are :mod:`up_llmflax.llm`; ``llmflax rules generate`` is the command.
"""

from up_llmflax.errors import GenerationFailed, RuleGenError
from up_llmflax.registry import Registry

from .generate import GenerationReport, generate_rules

RULE_SOURCES = Registry("rule_sources", {"analytic": "rulegen.analytic:rule_source",
                                         "llm": "rulegen.generate:rule_source"}, what="rule source",
                        error=RuleGenError)

__all__ = ["RULE_SOURCES", "GenerationFailed", "GenerationReport", "RuleGenError", "generate_rules"]
