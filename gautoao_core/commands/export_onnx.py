"""`gautoao export-onnx MODEL`: convert torch models to the ONNX files the ONNX plugins read.

The MODELs are contributed by plugins (hook ``gautoao_commands``, group ``export-onnx``); the
built-in models plugin adds ``clip``, ``dino``, ``sam``, ``hf-clip``, ``hf-dino`` and ``hf-sam``
(its ``export_commands`` module). Run it on a machine that has the torch
packages and the weights; copy the written files to the machine that runs the ONNX plugins.
"""

from __future__ import annotations

import argparse

from ._common import add_plugin_commands, configure_later


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("export-onnx", help="convert the torch CLIP / DINO / SAM models to ONNX files",
                       description=__doc__.split("\n\n")[0])
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])
    configure_later(p, _add_models)  # the registry is loaded only when export-onnx is used


def _add_models(p: argparse.ArgumentParser) -> None:
    msub = p.add_subparsers(dest="model", metavar="MODEL", parser_class=type(p))
    add_plugin_commands(msub, "export-onnx")
