"""Language-model clients (floor 1), used by rule generation (Stage 1), recovery (Stage 2) and the
LLM scorer (Stage 3) alike.

``make_backend("ollama" | "openai" | "llama-cpp", model=..., url=..., **options)`` returns an
:class:`LLMBackend`; its :meth:`~LLMBackend.chat` sends messages and returns an
:class:`LLMReply` with the text, latency and token counts.  All HTTP goes through
:func:`up_llmflax.llm.transport.request_json`.  :data:`BACKENDS` is the registry (entry-point
group ``llmflax.llm_backends``).
"""

from __future__ import annotations

from ..errors import ConfigError
from ..registry import Registry
from .base import LLMBackend, LLMReply, LLMSchemaError, Message, estimate_tokens

#: the backend used when none is named (engine, command line, bench): an Ollama server at OLLAMA_HOST
#: or 127.0.0.1:11434; ``llama-cpp`` runs the embedded Gemma 3 270M in-process with no server (weak)
DEFAULT_BACKEND = "ollama"

BACKENDS = Registry("llm_backends", {"ollama": "up_llmflax.llm.ollama:OllamaBackend",
                                     "openai": "up_llmflax.llm.openai_compat:OpenAIBackend",
                                     "llama-cpp": "up_llmflax.llm.llama_cpp:LlamaCppBackend"},
                    what="LLM backend", error=ConfigError)


def make_backend(name: str, model: str | None = None, url: str | None = None, **options) -> LLMBackend:
    factory = BACKENDS.get(name)
    try:
        return factory(model=model, url=url, **options)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"LLM backend '{name}': bad option: {exc}") from exc


__all__ = ["BACKENDS", "DEFAULT_BACKEND", "LLMBackend", "LLMReply", "LLMSchemaError", "Message", "make_backend",
           "estimate_tokens"]
