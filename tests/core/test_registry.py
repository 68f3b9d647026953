import types

import pytest
from pydantic import BaseModel

from gautoao_core import registry as registry_mod
from gautoao_core.errors import PluginError
from gautoao_core.hookspec import hookimpl
from gautoao_core.registry import ComponentSpec, PluginOptions, Registry, load_registry


class Opts(PluginOptions):
    pass


def _plugin(*specs):
    mod = types.SimpleNamespace()
    mod.gautoao_components = hookimpl(lambda: list(specs))
    return mod


def test_register_and_create(mock_registry):
    assert mock_registry.names("camera") == ["mock"]
    cam = mock_registry.create("camera", "mock", {"width": 16})
    assert cam.o.width == 16
    assert mock_registry.get("camera", "mock").distribution == "gautoao-tests"


def test_duplicate_name_names_both_providers(mock_registry):
    dup = _plugin(ComponentSpec("camera", "mock", Opts, lambda o: None))
    with pytest.raises(PluginError) as exc:
        mock_registry.register_plugin(dup, distribution="acme-cameras")
    assert "gautoao-tests" in str(exc.value) and "acme-cameras" in str(exc.value)
    # The failed plugin left nothing behind.
    assert len(mock_registry.specs("camera")) == 1


def test_same_name_in_other_kind_is_fine(mock_registry):
    mock_registry.register_plugin(_plugin(ComponentSpec("splatter", "mock-2", Opts, lambda o: None)), "x")
    assert "mock-2" in mock_registry.names("splatter")


def test_unknown_plugin_lists_installed(mock_registry):
    with pytest.raises(PluginError, match="installed segmenter plugins: mock"):
        mock_registry.get("segmenter", "sam-large")


@pytest.mark.parametrize("bad", [
    ComponentSpec("laser", "x", Opts, lambda o: None),
    ComponentSpec("camera", "bad name!", Opts, lambda o: None),
    ComponentSpec("camera", "x", dict, lambda o: None),  # type: ignore[arg-type]
    "not a spec",
])
def test_malformed_specs_rejected(bad):
    with pytest.raises(PluginError):
        Registry().register_plugin(_plugin(bad), "bad-dist")


def test_unavailable_component_reports_reason_and_refuses():
    reg = Registry()
    reg.register_plugin(_plugin(ComponentSpec("camera", "c", Opts, lambda o: object(), check=lambda: "no device")), "d")
    assert reg.get("camera", "c").availability() == (False, "no device")
    with pytest.raises(PluginError, match="not usable here: no device"):
        reg.create("camera", "c")


def test_broken_check_does_not_raise():
    def boom():
        raise RuntimeError("kaput")
    spec = ComponentSpec("camera", "c", Opts, lambda o: None, check=boom)
    ok, reason = spec.availability()
    assert not ok and "kaput" in reason


class _EP:
    def __init__(self, name, value, dist, load):
        self.name, self.value, self._load = name, value, load
        self.dist = types.SimpleNamespace(name=dist)

    def load(self):
        return self._load()


def test_failing_entry_point_is_reported_and_others_load(monkeypatch):
    good = _plugin(ComponentSpec("camera", "good", Opts, lambda o: None))

    def bad_load():
        raise ImportError("No module named 'acme_sdk'")

    monkeypatch.setattr(registry_mod, "_entry_points", lambda: [
        _EP("broken", "acme.plugin", "acme-broken", bad_load), _EP("good", "good.plugin", "good-dist", lambda: good)])
    reg = load_registry(autoload=True)
    assert reg.names("camera") == ["good"]
    assert len(reg.failures) == 1
    f = reg.failures[0]
    assert f.distribution == "acme-broken" and "acme_sdk" in f.error


def test_env_var_disables_autoload(monkeypatch):
    called = []
    monkeypatch.setattr(registry_mod, "_entry_points", lambda: called.append(1) or [])
    monkeypatch.setenv("GAUTOAO_DISABLE_PLUGIN_AUTOLOAD", "1")
    reg = load_registry()
    assert called == [] and reg.specs() == []
    monkeypatch.setenv("GAUTOAO_DISABLE_PLUGIN_AUTOLOAD", "0")
    load_registry()
    assert called == [1]


def test_options_model_validates_on_create(mock_registry):
    from pydantic import ValidationError

    from gautoao_core.errors import GautoaoError  # noqa: F401

    with pytest.raises(ValidationError):
        mock_registry.create("camera", "mock", {"widht": 3})
    assert issubclass(Opts, BaseModel)
