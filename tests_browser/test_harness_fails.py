"""The browser checks can fail: each fixture notebook breaks one thing, and the harness must
report that thing, under that check, and nothing else.

The fixtures are in ``tests_browser/fixtures/``; to see the failures as the notebook tests
report them: ``HANDSON_BROWSER_NOTEBOOKS=tests_browser/fixtures make test-browser``.
"""

from pathlib import Path

import pytest

import harness

FIXTURES = Path(__file__).resolve().parent / "fixtures"

# fixture -> (the check that must fail, phrases its report must contain)
EXPECTED = {
    "broken_markdown": ("markdown", ["3 H1 headings, expected exactly one",
                                     "shows literal # **"]),
    "raising_cell": ("runs", ["shows an error", "ValueError: this cell raises on purpose",
                              "shows stderr output", "1 code cell did not run"]),
    "frozen_panel": ("sliders", ["the image did not change after a key press",
                                 "the image did not change after a drag"]),
    "fragile_after_panel": ("after-panels", ["AssertionError: the slider has moved"]),
    "cut_figure": ("figures", ["has drawing on its edge, cut off"]),
    "broken_widget": ("widgets", ["Error displaying widget"]),
}


def test_every_fixture_is_expected():
    assert sorted(p.stem for p in FIXTURES.glob("*.ipynb")) == sorted(EXPECTED)


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_harness_reports_the_failure(report_of, name):
    report = report_of(FIXTURES / f"{name}.ipynb", harness.OUT_DIR / "fixtures")
    check, phrases = EXPECTED[name]
    seen = report.summary(check)
    assert seen, f"{name}: the {check!r} check found nothing wrong"
    for phrase in phrases:
        assert phrase in seen, f"{name}: {phrase!r} not in the report:\n{seen}"
    others = [str(p) for p in report.problems if p.check != check]
    assert not others, f"{name} breaks {check!r} only; the harness also blamed:\n" + \
        "\n".join(others)
