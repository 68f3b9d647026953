"""The default part selector answers every simulated object's labelled tasks with the labelled part."""

import pytest
from gautoao_plugins.sim.objects import OBJECT_NAMES, build_object

from gautoao_core.registry import load_registry
from gautoao_core.selection import select_part


@pytest.mark.parametrize("name", OBJECT_NAMES)
def test_expert_table_matches_sim_labels(name, tmp_path):
    info = build_object(name).labels_info()
    expert = load_registry().create("part_selector", "expert")
    parts = list(info["parts"].values())
    assert len(info["tasks"]) >= 2
    for t in info["tasks"]:
        ans = select_part([expert], info["description"], t["task"], parts, info["synonyms"], tmp_path / "log.jsonl")
        assert ans.part == t["part"], f"{name}: {t['task']!r} -> {ans.part!r}, labels say {t['part']!r}"
