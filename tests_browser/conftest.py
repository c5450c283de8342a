"""One JupyterLab server and one headless Chromium for the whole browser session.

The notebooks under test are ``notebooks/*.ipynb`` unless ``HANDSON_BROWSER_NOTEBOOKS`` names
other files or folders (``os.pathsep``-separated), e.g. the failing fixtures:

    HANDSON_BROWSER_NOTEBOOKS=tests_browser/fixtures make test-browser

Each notebook is opened, run and checked once (:func:`harness.check_notebook`); the tests read
its report. Screenshots and a JSON report per notebook go to ``build/browser/``.
"""

from __future__ import annotations

import pytest

import harness


@pytest.fixture(scope="session")
def lab():
    server = harness.LabServer()
    server.start()
    try:
        yield server
    finally:
        server.stop()  # by its PID, even when a test failed (atexit and SIGTERM do it too)


@pytest.fixture(scope="session")
def browser():
    b = harness.Browser()
    b.start()
    try:
        yield b
    finally:
        b.stop()


@pytest.fixture(scope="session")
def report_of(lab, browser):
    """``report_of(path, out_dir=...)``: the notebook's report, computed once per session."""
    cache: dict = {}

    def get(path, out_dir=harness.OUT_DIR):
        key = (str(path), str(out_dir))
        if key not in cache:
            try:
                cache[key] = harness.check_notebook(lab, browser, path, out_dir)
            except Exception as exc:  # keep it: the other checks of this notebook fail alike
                cache[key] = exc
        result = cache[key]
        if isinstance(result, Exception):
            raise result
        return result

    return get
