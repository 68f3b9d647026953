"""Answer validation, vocabulary mapping, the expert table and the fixed selector."""

from __future__ import annotations

import gautoao_plugins.selectors as selectors_plugin
import pytest
from gautoao_plugins.selectors.expert import load_table

from gautoao_core.errors import ConfigError, SelectionError
from gautoao_core.registry import Registry
from gautoao_core.selection import Vocabulary, normalise_phrase, select_part, validate_answer, word_forms

SUNFLOWER_VOCAB = Vocabulary.build(["blossoms", "stems", "leaves"],
                                   {"blossoms": ["flower head", "bloom"], "stem": ["stalk"]})


@pytest.fixture
def registry():
    reg = Registry()
    reg.register_plugin(selectors_plugin, distribution="gautoao")
    return reg


@pytest.mark.parametrize("raw, part", [
    ("Stems.", "stems"),
    ('"the stem"', "stems"),
    ("**Blossoms**", "blossoms"),
    ("Answer: leaves", "leaves"),
    ("leaf", "leaves"),
    ("Flower heads", "blossoms"),
    ("its stalk", "stems"),
    ("sunflower stems", "stems"),
    ("<think>the vase needs the long part</think>\nstem", "stems"),
    ("  `Bloom`  ", "blossoms"),
    ("Blossoms \U0001F33B", "blossoms"),
    ("- stem", "stems"),
])
def test_valid_answers_map_to_canonical_parts(raw, part):
    v = validate_answer(raw, SUNFLOWER_VOCAB)
    assert v.ok, v.reason
    assert v.part == part


@pytest.mark.parametrize("raw, why", [
    ("", "empty"),
    ("   \n ", "empty"),
    (None, "no answer"),
    ("The stems are the most useful part.", "sentence"),
    ("It is the stem", "sentence"),
    ("Stems\nbecause they go into water", "lines"),
    ("blossoms and stems", "more than one"),
    ("stem, leaf", "more than one"),
    ("part 3", "not a word"),
    ("the long green thin stem part", "at most 4"),
    ("roots", "not a known part"),
    ("Stem? Maybe.", "sentence"),
    ('"the"', "empty"),
])
def test_invalid_answers_are_rejected_with_a_reason(raw, why):
    v = validate_answer(raw, SUNFLOWER_VOCAB)
    assert not v.ok
    assert why in v.reason


def test_without_vocabulary_a_clean_phrase_is_returned():
    assert validate_answer("The Flower-Head.").part == "flower head"
    assert validate_answer("I would grab the handle").ok is False


def test_ambiguous_synonym_is_rejected():
    vocab = Vocabulary.build(["blade", "shaft"], {"blade": ["metal part"], "shaft": ["metal part"]})
    v = validate_answer("metal part", vocab)
    assert not v.ok and "ambiguous" in v.reason


@pytest.mark.parametrize("plural, singular", [("leaves", "leaf"), ("knives", "knife"), ("bodies", "body"),
                                              ("stems", "stem"), ("glasses", "glass"), ("tips", "tip")])
def test_word_forms_cover_english_plurals(plural, singular):
    assert singular in word_forms(plural)


def test_normalise_phrase():
    assert normalise_phrase("  A   BOUQUET of Sunflowers! ") == "bouquet of sunflowers"
    assert normalise_phrase("put * in* the vase", keep_wildcards=True) == "put * in* vase"
    assert normalise_phrase("put * in the vase") == "put in vase"


# ------------------------------------------------------------------------------ expert table

SIX = {
    "a bouquet of sunflowers": {"blossoms", "stems", "leaves"},
    "a mug": {"handle", "body"},
    "a hammer": {"head", "handle"},
    "a knife": {"blade", "handle"},
    "a screwdriver": {"handle", "shaft", "tip"},
    "a spray bottle": {"trigger", "nozzle", "body"},
}


def test_default_table_covers_the_six_objects_with_at_least_two_tasks_each():
    entries = load_table(None)
    for obj, parts in SIX.items():
        name = normalise_phrase(obj)
        matching = [e for e in entries if any(p.exact(name) or p.pattern(name) for p in e.names)]
        assert len(matching) == 1, obj  # each object has one entry, and no entry steals another's
        entry = matching[0]
        assert entry.vocabulary is not None and set(entry.vocabulary.canonical) == parts
        answered = {part for _, part in entry.tasks}
        assert len(entry.tasks) >= 2 and len(answered) >= 2, obj
        assert answered <= parts


@pytest.mark.parametrize("obj, task, part", [
    ("a bouquet of sunflowers", "enjoy it", "blossoms"),  # the paper's two tasks
    ("a bouquet of sunflowers", "put it into the vase", "stems"),
    ("  A BOUQUET of   sunflowers ", "Enjoy it!", "blossoms"),  # case, whitespace, punctuation
    ("sunflowers", "Put the flowers in a tall vase", "stems"),  # wildcard "put * in* vase"
    ("a coffee mug", "hang it on a hook", "handle"),
    ("a red mug", "fill it with tea", "body"),  # object by wildcard "*mug"
    ("a claw hammer", "drive a nail into the board", "head"),
    ("a kitchen knife", "slice the bread", "blade"),
    ("a knife", "hand it over to the chef", "handle"),
    ("a screwdriver", "tighten the screw", "tip"),
    ("a screwdriver", "stir the paint", "shaft"),
    ("a spray bottle", "spray the plants", "trigger"),
    ("a spray bottle", "aim it at the plant", "nozzle"),
])
def test_expert_lookups(registry, obj, task, part):
    sel = registry.create("part_selector", "expert", {})
    assert sel.select(obj, task).part == part


def test_expert_speaks_the_callers_vocabulary(registry):
    sel = registry.create("part_selector", "expert", {})
    ans = sel.select("a bouquet of sunflowers", "enjoy it", ["flower head", "stalk", "leaf"])
    assert ans.part == "flower head" and ans.raw == "blossoms"
    ans = select_part([sel], "a bouquet of sunflowers", "put it into the vase", ["blossom", "stem", "leaf"])
    assert ans.part == "stem"


def test_unknown_pair_raises(registry):
    sel = registry.create("part_selector", "expert", {})
    with pytest.raises(SelectionError, match="no table entry"):
        sel.select("a garden gnome", "enjoy it")
    with pytest.raises(SelectionError, match="no table entry"):
        sel.select("a mug", "juggle it")


def test_user_table_takes_precedence(registry, tmp_path):
    table = tmp_path / "mine.yaml"
    table.write_text(
        "objects:\n"
        "  - object: [bouquet of sunflowers]\n"
        "    tasks:\n"
        "      - {task: enjoy it, part: leaves}\n"
        "  - object: '*sunflower*'\n"
        "    tasks:\n"
        "      - {task: smell it, part: leaves}\n"
        "  - object: '*gnome*'\n"
        "    parts: {hat: [cap], beard: []}\n"
        "    tasks:\n"
        "      - {task: ['paint *'], part: cap}\n")
    sel = registry.create("part_selector", "expert", {"table": str(table)})
    assert sel.select("a bouquet of sunflowers", "enjoy it").part == "leaves"
    assert sel.select("a bouquet of sunflowers", "smell it").part == "leaves"  # a user pattern beats a default phrase
    assert sel.select("a bouquet of sunflowers", "put it into the vase").part == "stems"  # default still there
    assert sel.select("a garden gnome", "paint it red").part == "cap"
    only = registry.create("part_selector", "expert", {"table": str(table), "use_default_table": False})
    with pytest.raises(SelectionError):
        only.select("a mug", "hang it on a hook")


@pytest.mark.parametrize("text, problem", [
    ("objects:\n  - object: mug\n    tasks: []\n", "tasks"),
    ("objects:\n  - object: mug\n    parts: {handle: []}\n    tasks:\n      - {task: x, part: lid}\n", "lid"),
    ("objects: [\n", "not valid YAML"),
    ("objects:\n  - object: mug\n    colour: red\n    tasks:\n      - {task: x, part: y}\n", "colour"),
])
def test_bad_user_tables_raise_config_errors(registry, tmp_path, text, problem):
    table = tmp_path / "bad.yaml"
    table.write_text(text)
    with pytest.raises(ConfigError, match=problem) as info:
        registry.create("part_selector", "expert", {"table": str(table)})
    assert str(table) in str(info.value)


def test_missing_user_table(registry, tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        registry.create("part_selector", "expert", {"table": str(tmp_path / "nope.yaml")})


def test_fixed_selector(registry):
    sel = registry.create("part_selector", "fixed", {"part": " stem "})
    assert sel.select("anything", "any task").part == "stem"
    with pytest.raises(ConfigError, match="'part' is empty"):
        registry.create("part_selector", "fixed", {})
