"""Built-in part selectors: ``openai`` (any OpenAI-compatible chat endpoint), ``expert`` (a YAML
table, the default: no network needed) and ``fixed`` (the part written in the config).

Chain them with :func:`gautoao_core.selection.select_part`, which validates each answer, re-asks,
falls back to the next selector and logs every exchange.
"""

from __future__ import annotations

from gautoao_core.hookspec import hookimpl
from gautoao_core.registry import ComponentSpec

from .expert import ExpertOptions
from .fixed import FixedOptions
from .openai_selector import OpenAIOptions


def _openai(options: OpenAIOptions):
    from .openai_selector import make_openai

    return make_openai(options)


def _expert(options: ExpertOptions):
    from .expert import make_expert

    return make_expert(options)


def _fixed(options: FixedOptions):
    from .fixed import make_fixed

    return make_fixed(options)


@hookimpl
def gautoao_components():
    return [
        ComponentSpec(kind="part_selector", name="openai", options=OpenAIOptions, factory=_openai,
                      summary="asks any OpenAI-compatible chat endpoint (OpenAI, Ollama, vLLM, LM Studio)"),
        ComponentSpec(kind="part_selector", name="expert", options=ExpertOptions, factory=_expert,
                      summary="looks (object, task) up in a YAML table with synonyms and wildcards (no network)"),
        ComponentSpec(kind="part_selector", name="fixed", options=FixedOptions, factory=_fixed,
                      summary="answers the part written in the config"),
    ]
