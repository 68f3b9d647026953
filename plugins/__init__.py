"""Built-in GauTOAO plugins, installed as ``gautoao_plugins``.

Each sub-package is one plugin module registered through the ``gautoao.plugins`` entry-point
group, exactly as a third-party plugin would be.
"""
