"""Execution time of each notebook, headless, top to bottom (kernel start included)."""

import os
import sys
import time
from pathlib import Path

from handson_lab.cli import execute

ROOT = Path(__file__).resolve().parents[1]


def main():
    os.environ["HANDSON_LAB_HEADLESS"] = "1"
    for nb in sorted((ROOT / "notebooks").glob("[0-9]*.ipynb")):
        t0 = time.perf_counter()
        execute(nb)
        print(f"{nb.name}: {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    sys.exit(main())
