"""Built-in part selectors: ``openai`` (any OpenAI-compatible chat endpoint), ``expert`` (a YAML
table, the default: no network needed) and ``fixed`` (the part written in the config).

Chain them with :func:`gautoao_core.selection.select_part`, which validates each answer, re-asks,
falls back to the next selector and logs every exchange.
"""

from __future__ import annotations

import string
import urllib.parse

from pydantic import Field, field_validator

from gautoao_core.hookspec import hookimpl
from gautoao_core.registry import ComponentSpec, PluginOptions, lazy

DEFAULT_SYSTEM_PROMPT = (
    "You help a robot reason about objects. You answer with the name of one object part and nothing else."
)
#: The paper's intent in our words: the robot holds O, must do T, name the single most useful part.
DEFAULT_PROMPT_TEMPLATE = (
    "A robot is holding {object} in its gripper. It has to do this task: \"{task}\".\n"
    "Which single part of the object matters most for doing this task?{vocabulary}\n"
    "Reply with the name of that one part only (at most four words), with no explanation."
)
_PLACEHOLDERS = {"object", "task", "vocabulary"}


class OpenAIOptions(PluginOptions):
    base_url: str = Field("https://api.openai.com/v1", description=(
        "Base URL of the OpenAI-compatible API (the part before /chat/completions), e.g. "
        "http://127.0.0.1:11434/v1 for Ollama, http://127.0.0.1:8000/v1 for vLLM."))
    model: str = Field("gpt-4o-mini", description="Model name the server knows, e.g. gpt-4o-mini or llama3.1:8b.")
    api_key_env: str | None = Field("OPENAI_API_KEY", description=(
        "Name of the environment variable holding the API key (the key itself never goes in a config); "
        "null or empty for local servers that need no key."))
    timeout_s: float = Field(30.0, gt=0, le=600, description=(
        "Deadline of one HTTP request in seconds: connecting, sending and the whole answer, however slowly "
        "the server sends it."))
    retries: int = Field(2, ge=0, le=10, description=(
        "Extra attempts after a timeout, connection error or HTTP 408/409/425/429/5xx (0 = try once)."))
    backoff_s: float = Field(1.0, ge=0, le=60, description=(
        "Wait before the first retry in seconds, doubled for each further retry; a server's "
        "Retry-After header is honoured up to max_backoff_s."))
    max_backoff_s: float = Field(20.0, ge=0, le=300, description="Longest wait between two attempts, seconds.")
    temperature: float = Field(0.0, ge=0, le=2, description="Sampling temperature; 0 gives the most repeatable answers.")
    max_tokens: int = Field(16, ge=1, le=4096, description=(
        "Most tokens the model may produce; a part name needs few (raise it for reasoning models)."))
    system_prompt: str = Field(DEFAULT_SYSTEM_PROMPT, description="System message sent before the question.")
    prompt_template: str = Field(DEFAULT_PROMPT_TEMPLATE, description=(
        "The question; placeholders {object}, {task} (both required) and {vocabulary} (filled with "
        "' Choose one of: <parts>.' when the object's parts are known, else empty)."))

    @field_validator("prompt_template")
    @classmethod
    def _check_template(cls, value: str) -> str:
        try:
            fields = {name for _, name, _, _ in string.Formatter().parse(value) if name is not None}
        except ValueError as exc:
            raise ValueError(f"prompt_template is not a valid format string ({exc}); write literal braces as {{{{ }}}}") from exc
        unknown = fields - _PLACEHOLDERS
        if unknown:
            raise ValueError(f"prompt_template has unknown placeholders {sorted(unknown)}; allowed: {sorted(_PLACEHOLDERS)}")
        missing = {"object", "task"} - fields
        if missing:
            raise ValueError(f"prompt_template must contain {sorted(missing)}")
        return value

    @field_validator("base_url")
    @classmethod
    def _check_url(cls, value: str) -> str:
        parts = urllib.parse.urlsplit(value)
        if parts.scheme not in {"http", "https"} or not parts.hostname:
            raise ValueError(f"base_url must be an http(s) URL such as https://api.openai.com/v1, got {value!r}")
        return value


class ExpertOptions(PluginOptions):
    table: str | None = Field(None, description=(
        "Path of your own YAML table (same format as the shipped expert_table.yaml); its entries "
        "take precedence over the default table. null = default table only."))
    use_default_table: bool = Field(True, description="Also use the shipped table plugins/selectors/expert_table.yaml.")


class FixedOptions(PluginOptions):
    part: str = Field("", description="The part to answer for every task, e.g. 'stem' (required; empty is refused).")


@hookimpl
def gautoao_components():
    return [
        ComponentSpec(kind="part_selector", name="openai", options=OpenAIOptions, factory=lazy("gautoao_plugins.selectors.openai_selector:make_openai"),
                      summary="asks any OpenAI-compatible chat endpoint (OpenAI, Ollama, vLLM, LM Studio)"),
        ComponentSpec(kind="part_selector", name="expert", options=ExpertOptions, factory=lazy("gautoao_plugins.selectors.expert:make_expert"),
                      summary="looks (object, task) up in a YAML table with synonyms and wildcards (no network)"),
        ComponentSpec(kind="part_selector", name="fixed", options=FixedOptions, factory=lazy("gautoao_plugins.selectors.fixed:make_fixed"),
                      summary="answers the part written in the config"),
    ]
