"""Fixtures shared by the selector tests: a registry with the built-in selectors, a fake chat server."""

from __future__ import annotations

import gautoao_plugins.selectors as selectors_plugin
import pytest
from fake_chat_server import FakeChatServer

from gautoao_core.registry import Registry


@pytest.fixture
def registry():
    reg = Registry()
    reg.register_plugin(selectors_plugin, distribution="gautoao")
    return reg


@pytest.fixture
def server():
    s = FakeChatServer().start()
    yield s
    s.stop()
