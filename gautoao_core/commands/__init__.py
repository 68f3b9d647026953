"""Sub-commands of the ``gautoao`` CLI, one module each (see gautoao_core/cli.py)."""
