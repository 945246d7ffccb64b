"""Language-model backends behind one interface, chosen by name.

``make_backend("ollama" | "openai" | "llama-cpp", model=..., url=..., **options)`` returns an
:class:`LLMBackend`; its :meth:`~LLMBackend.chat` sends messages and returns an
:class:`LLMReply` with the text, latency and token counts.  All HTTP goes through
:func:`rulegen.llm.transport.request_json`.
"""

from __future__ import annotations

from typing import Callable

from ..errors import RuleGenError
from .base import LLMBackend, LLMReply, Message, estimate_tokens


def _ollama(**kw) -> LLMBackend:
    from .ollama import OllamaBackend
    return OllamaBackend(**kw)


def _openai(**kw) -> LLMBackend:
    from .openai_compat import OpenAIBackend
    return OpenAIBackend(**kw)


def _llama_cpp(**kw) -> LLMBackend:
    from .llama_cpp import LlamaCppBackend
    return LlamaCppBackend(**kw)


#: name -> factory(model=, url=, **options)
BACKENDS: dict[str, Callable[..., LLMBackend]] = {"ollama": _ollama, "openai": _openai, "llama-cpp": _llama_cpp}


def make_backend(name: str, model: str | None = None, url: str | None = None, **options) -> LLMBackend:
    try:
        factory = BACKENDS[name]
    except KeyError:
        raise RuleGenError(f"unknown LLM backend '{name}'; choose one of: {', '.join(BACKENDS)}") from None
    try:
        return factory(model=model, url=url, **options)
    except (TypeError, ValueError) as exc:
        raise RuleGenError(f"LLM backend '{name}': bad option: {exc}") from exc


__all__ = ["BACKENDS", "LLMBackend", "LLMReply", "Message", "make_backend", "estimate_tokens"]
