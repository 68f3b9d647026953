"""Fixtures for the sim world tests: small images, fresh worlds, the sim plugin registered by hand."""

from __future__ import annotations

import pytest


@pytest.fixture(autouse=True)
def _fresh_worlds():
    from gautoao_plugins.sim.scene import reset_worlds

    reset_worlds()
    yield
    reset_worlds()


@pytest.fixture
def sim_registry():
    import gautoao_plugins.sim as sim

    from gautoao_core.registry import Registry

    reg = Registry()
    reg.register_plugin(sim, distribution="gautoao")
    return reg

