"""Stage 1 of LLM-Flax: relaxation and complementary rules from a PDDL domain.

* :mod:`rulegen.llm` — language-model backends (Ollama, OpenAI-compatible servers, in-process GGUF);
* :mod:`rulegen.prompts` — the versioned prompts;
* :mod:`rulegen.checks` — ValidateRules on model answers, dedup and the predicate filter;
* :mod:`rulegen.generate` — the self-correction loop and the artifact;
* :mod:`rulegen.cli` — ``tools/gen_rules``.
"""

from .errors import GenerationFailed, LLMError, RuleGenError
from .generate import GenerationReport, generate_rules

__all__ = ["generate_rules", "GenerationReport", "GenerationFailed", "LLMError", "RuleGenError"]
