"""Every notebook, in JupyterLab in headless Chromium: one test per notebook and check.

What each check looks at is in ``harness.CHECKS``; a failure lists what was seen on the page,
cell by cell, and the screenshots in ``build/browser/`` show it.
"""

import pytest

import harness

NOTEBOOKS = harness.notebooks_to_test()
CASES = [pytest.param(nb, check, id=f"{nb.stem}-{check}")
         for nb in NOTEBOOKS for check in harness.CHECKS]


def test_there_are_notebooks():
    assert NOTEBOOKS, "no notebook to test (notebooks/ or HANDSON_BROWSER_NOTEBOOKS is empty)"
    missing = [str(nb) for nb in NOTEBOOKS if not nb.is_file()]
    assert not missing, f"no such notebook: {', '.join(missing)}"


@pytest.mark.parametrize("notebook, check", CASES)
def test_notebook_in_browser(report_of, notebook, check):
    report = report_of(notebook)
    if check in ("sliders", "after-panels") and not report.panels:
        pytest.skip("no gain panel in this notebook")
    problems = report.by_check(check)
    shots = report.screenshots + [p.screenshot for p in report.panels]
    assert not problems, (f"{notebook.name}: {harness.CHECKS[check]}; seen instead:\n"
                          + report.summary(check) + "\nscreenshots: " + ", ".join(shots))
