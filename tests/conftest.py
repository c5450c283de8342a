import os

import matplotlib
import pytest

matplotlib.use("Agg")
os.environ.setdefault("HANDSON_LAB_HEADLESS", "1")


@pytest.fixture
def fresh_answers(monkeypatch):
    """No recorded answers before or after the test, and no answers file named."""
    from handson_lab import answers

    monkeypatch.delenv(answers.ANSWERS_ENV, raising=False)
    answers.clear()
    yield
    answers.clear()
