"""Built-in plugin module 'models' (placeholder: contributes nothing yet)."""

from gautoao_core.hookspec import hookimpl


@hookimpl
def gautoao_components():
    return []
