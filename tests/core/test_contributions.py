"""What plugins contribute besides components (hooks gautoao_commands, gautoao_worlds), the core's
independence from the built-in plugins, and the ground-truth object."""

from __future__ import annotations

import json
import re
import types
from pathlib import Path

import numpy as np
import pytest

from gautoao_core.contributions import CommandSpec, WorldSpec, benchmark
from gautoao_core.errors import GautoaoError, PluginError
from gautoao_core.hookspec import hookimpl
from gautoao_core.registry import Registry
from gautoao_core.truth import PART_BASE, GroundTruth, GroundTruthInfo, is_part, part_label

CORE = Path(__file__).resolve().parents[2] / "gautoao_core"


def _plugin(commands=(), worlds=()):
    mod = types.SimpleNamespace(__name__="acme")
    mod.gautoao_commands = hookimpl(lambda: list(commands))
    mod.gautoao_worlds = hookimpl(lambda: list(worlds))
    return mod


def _world(name="toy", objects=("cube",)):
    return WorldSpec(name, lambda: objects, lambda o: [f"capture.camera.object={o}"], lambda d, s: d)


def test_the_core_names_no_plugin_package():
    hits = [str(p.relative_to(CORE)) for p in CORE.rglob("*.py") if "gautoao_plugins" in p.read_text()]
    assert hits == []


def test_plugin_commands_reach_the_cli(monkeypatch, mock_registry, capsys):
    from gautoao_core.cli import main

    seen = []

    def hello(args):
        seen.append(args.who)
        return 0

    def rows(json: bool = False, quick: bool = False):
        return [{"quick": quick}]

    mock_registry.register_plugin(_plugin([
        CommandSpec("", "hello", "greet", lambda p: p.add_argument("who"), hello),
        benchmark("toy", "a toy benchmark", rows),
    ]), "acme-dist")
    monkeypatch.setattr("gautoao_core.registry.load_registry", lambda autoload=None: mock_registry)
    assert main(["hello", "world"]) == 0 and seen == ["world"]
    assert main(["bench", "toy", "--quick", "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == [{"quick": True}]
    assert main(["plugins", "--json"]) == 0
    listed = {(r["kind"], r["name"]): r for r in json.loads(capsys.readouterr().out)}
    assert listed[("command", "hello")]["distribution"] == "acme-dist" and ("command", "bench toy") in listed


def test_a_plugin_command_never_replaces_a_core_command(monkeypatch, mock_registry, capsys):
    from gautoao_core.cli import main

    mock_registry.register_plugin(_plugin([CommandSpec("", "plugins", "hijack", lambda p: None, lambda a: 7),
                                           benchmark("splat", "hijack", lambda json=False: [7])]), "x")
    monkeypatch.setattr("gautoao_core.registry.load_registry", lambda autoload=None: mock_registry)
    assert main(["plugins", "--json"]) == 0
    listed = {(r["kind"], r["name"]): r for r in json.loads(capsys.readouterr().out)}
    for name in ("plugins", "bench splat"):
        assert listed[("command", name)]["available"] is False
        assert listed[("command", name)]["reason"] == "skipped: the core has a command of that name"
    with pytest.raises(SystemExit):
        main(["bench", "splat", "--help"])
    out = capsys.readouterr()
    assert "'splat' from x is skipped" in out.err and "--backend" in out.out  # the core's splat benchmark


def test_duplicate_and_malformed_contributions_are_refused():
    reg = Registry()
    reg.register_plugin(_plugin([benchmark("toy", "", lambda json=False: [])], [_world()]), "first")
    with pytest.raises(PluginError, match="duplicate command 'gautoao bench toy'.*'first' and by 'second'"):
        reg.register_plugin(_plugin([benchmark("toy", "", lambda json=False: [])]), "second")
    with pytest.raises(PluginError, match="duplicate evaluation world 'toy'"):
        reg.register_plugin(_plugin(worlds=[_world()]), "third")
    with pytest.raises(PluginError, match="unknown group 'frobnicate'"):
        reg.register_plugin(_plugin([CommandSpec("frobnicate", "x", "", lambda p: None, lambda a: 0)]), "fourth")
    with pytest.raises(PluginError, match="expected WorldSpec"):
        reg.register_plugin(_plugin(worlds=["sim"]), "fifth")
    # the refused plugins left nothing behind
    assert [c.name for c in reg.commands("bench")] == ["toy"] and [w.name for w in reg.worlds()] == ["toy"]
    assert reg.commands("bench")[0].distribution == "first"


def test_world_lookup_names_the_installed_worlds():
    reg = Registry()
    with pytest.raises(PluginError, match=r"installed evaluation worlds: \(none installed\)"):
        reg.world()
    reg.register_plugin(_plugin(worlds=[_world("a")]), "d")
    assert reg.world().name == "a"
    reg.register_plugin(_plugin(worlds=[_world("b")]), "e")
    with pytest.raises(PluginError, match="name one of them; installed evaluation worlds: a, b"):
        reg.world()
    with pytest.raises(PluginError, match="unknown evaluation world 'c'"):
        reg.world("c")
    assert reg.world("b").name == "b"


def test_eval_refuses_an_object_the_world_lacks(monkeypatch, tmp_path, capsys):
    from gautoao_core.cli import main

    reg = Registry()
    reg.register_plugin(_plugin(worlds=[_world()]), "d")
    monkeypatch.setattr("gautoao_core.registry.load_registry", lambda autoload=None: reg)
    assert main(["eval", "--objects", "sphere", "--out", str(tmp_path / "e")]) == 2
    assert "unknown object(s) ['sphere']; the toy world has ['cube']" in capsys.readouterr().err


def test_sim_world_sets_the_strength_of_its_three_models():
    import gautoao_plugins.sim as sim

    reg = Registry()
    reg.register_plugin(sim, "gautoao")
    world = reg.world("sim")
    assert {"sunflowers", "mug", "hammer"} <= set(world.objects())
    assert world.capture_overrides("mug") == ["capture.camera.object=mug"]
    base = {"preprocess": {"clip": {"plugin": "sim-clip", "seed": 3}}}
    out = world.with_strength(base, 2.0)
    assert out["preprocess"] == {"clip": {"plugin": "sim-clip", "seed": 3, "strength": 2.0},
                                 "segmenter": {"plugin": "sim-sam", "strength": 2.0},
                                 "dino": {"plugin": "sim-dino", "strength": 2.0}}
    assert "strength" not in base["preprocess"]["clip"]  # a copy
    with pytest.raises(GautoaoError, match="preprocess.clip is 'hf-clip'"):
        world.with_strength({"preprocess": {"clip": {"plugin": "hf-clip"}}}, 1.0)


def test_ground_truth_of_a_view():
    labels = np.array([[0, 1], [PART_BASE, part_label(1)]], np.uint8)
    info = GroundTruthInfo.from_json({"object": "mug", "parts": {"11": "rim", "10": "handle"}})
    gt = GroundTruth.of_view(labels, 4, info)
    assert gt.view_id == 4 and gt.object_description == "mug"
    assert gt.label_names == {10: "handle", 11: "rim", 1: "gripper"}
    described = info.model_copy(update={"description": "a blue mug"})
    assert GroundTruth.of_view(labels, 4, described).object_description == "a blue mug"
    assert GroundTruth.of_view(None, 4, info) is None
    assert GroundTruth.of_view(labels, 4, None).label_names is None  # labels without labels.json
    assert is_part(labels).tolist() == [[False, False], [True, True]]
    with_gripper = GroundTruthInfo.from_json({"parts": {"10": "handle", "11": "rim", "1": "gripper"}})
    assert with_gripper.part_names == {10: "handle", 11: "rim"} and with_gripper.label_ids == {0, 1, 10, 11}


LABELS_JSON = {"object": "mug", "description": "a white mug", "parts": {"10": "handle", "11": "body"},
               "synonyms": {"handle": ["grip"]}, "tasks": [{"task": "drink", "part": "body", "note": "kept"}],
               "class": "touching", "labels": {"0": "background", "1": "gripper"}, "source": "a hand"}


def test_labels_json_round_trips_through_its_model(tmp_path):
    truth = GroundTruthInfo.from_json(LABELS_JSON)
    assert truth.klass == "touching" and truth.phrase == "a white mug" and truth.tasks[0].part == "body"
    assert truth.parts == {10: "handle", 11: "body"}
    truth.save(tmp_path / GroundTruthInfo.FILE)
    assert json.loads((tmp_path / "labels.json").read_text()) == LABELS_JSON  # same JSON, unknown keys kept
    assert GroundTruthInfo(object="cup").to_json() == {"object": "cup"}  # nothing the caller did not give


@pytest.mark.parametrize(("edit", "problem"), [
    ({"parts": ["handle"]}, "'parts' must be an object {id: name}, got list"),
    ({"parts": {"ten": "handle"}}, "'parts' key 'ten' is not an integer label id"),
    ({"tasks": [{"task": "drink"}]}, "'tasks' must be a list of {task: .., part: ..}"),
    ({"class": 3}, "'class' must be text"),
])
def test_a_bad_labels_json_names_its_problem(edit, problem):
    with pytest.raises(ValueError, match=re.escape(f"labels.json: {problem}")):
        GroundTruthInfo.from_json({**LABELS_JSON, **edit})


def test_meta_json_keeps_the_ground_truth_and_reads_the_old_key():
    from gautoao_core.reconstruct.meta import SceneMeta

    old = SceneMeta.model_validate({"labels_info": LABELS_JSON})
    assert old.ground_truth is not None and old.ground_truth.klass == "touching"
    again = SceneMeta.model_validate(json.loads(json.dumps(old.model_dump(mode="json"))))
    assert again.ground_truth == old.ground_truth


def test_a_camera_knows_no_ground_truth_unless_it_says():
    import gautoao_plugins.sim as sim
    from mock_plugins import MockCamera, MockCameraOptions

    assert MockCamera(MockCameraOptions()).ground_truth() is None  # the interface's default
    reg = Registry()
    reg.register_plugin(sim, "gautoao")
    truth = reg.create("camera", "sim", {"object": "mug", "width": 64, "height": 48}).ground_truth()
    assert isinstance(truth, GroundTruthInfo) and truth.object == "mug" and truth.part_names


def test_lazy_factory_imports_the_implementation_on_first_build(monkeypatch):
    import sys

    import gautoao_plugins.splatters as splatters

    from gautoao_core.registry import lazy

    monkeypatch.delitem(sys.modules, "gautoao_plugins.splatters.cpu", raising=False)
    reg = Registry()
    reg.register_plugin(splatters, "gautoao")
    assert "gautoao_plugins.splatters.cpu" not in sys.modules  # registering imported nothing of it
    splatter = reg.create("splatter", "cpu", {"threads": 1})
    assert type(splatter).__module__ == "gautoao_plugins.splatters.cpu" and splatter.options.threads == 1
    with pytest.raises(PluginError, match="write it as 'package.module:attribute'"):
        lazy("gautoao_plugins.splatters.cpu.CpuSplatter")


def test_built_in_plugins_still_load_after_their_benchmark_modules_are_imported():
    # A package-level name equal to a submodule's is replaced by that module once it is imported:
    # the built-in plugins' hooks must not depend on such a name (building the CLI imports them).
    import importlib

    from gautoao_core.registry import load_registry

    for mod in ("gautoao_plugins.models.benchmark", "gautoao_plugins.sim.benchmark", "gautoao_plugins.colmap.benchmark"):
        importlib.import_module(mod)
    reg = load_registry()
    assert reg.failures == []
    assert {"models", "sim", "poses"} <= {c.name for c in reg.commands("bench")}
    assert "sim" in reg.names("camera")
