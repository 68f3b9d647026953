"""docs/config-reference.md is generated from the option models: it must match them."""

from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def test_config_reference_is_current():
    from gautoao_core.config import reference_markdown
    from gautoao_core.registry import load_registry

    want = reference_markdown(load_registry())
    have = (REPO / "docs" / "config-reference.md").read_text()
    assert have == want, "docs/config-reference.md is stale: run `gautoao config reference > docs/config-reference.md`"


def test_docs_link_targets_exist():
    import re

    for md in [REPO / "README.md", *(REPO / "docs").glob("*.md")]:
        for target in re.findall(r"\]\(([^)#:]+\.md)\)", md.read_text()):
            assert (md.parent / target).exists(), f"{md.name} links to missing {target}"
