"""A part the views show but no Gaussian carries is reported as missing from the reconstruction."""

from gautoao_core.query.evaluate import MISSING_MIN_VIEWS, missing_parts


def _row(obj, part, mode, truth, n_views):
    return {"object": obj, "part": part, "mode": mode, "truth_gaussians": truth, "views": [{}] * n_views}


def test_missing_parts_are_those_seen_but_never_reconstructed():
    rows = [_row("radio", "antenna", "gautoao", 0, 8), _row("radio", "antenna", "langsplat", 0, 8),
            _row("radio", "body", "gautoao", 4000, 8), _row("probe", "tip", "gautoao", 7, 8),
            _row("pen", "clip", "gautoao", 0, MISSING_MIN_VIEWS - 1), _row("jar", "seal", "gautoao", -1, 8)]
    assert missing_parts(rows) == ["radio: antenna (8 views)"]
    assert missing_parts([_row("pen", "clip", "gautoao", 0, MISSING_MIN_VIEWS)]) == [f"pen: clip ({MISSING_MIN_VIEWS} views)"]
