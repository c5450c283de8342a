"""Import time of handson_lab in a fresh interpreter (median of 5 runs).

Prints the bare package import (submodules load on first use) and the import of everything a
notebook uses (params, symbolic, analysis, plots, widgets, answers).
"""

import statistics
import subprocess
import sys

SNIPPET = ("import time; t = time.perf_counter(); {stmt}; "
           "print(time.perf_counter() - t)")
CASES = {
    "import handson_lab": "import handson_lab",
    "import what a notebook uses": "from handson_lab import params, symbolic, analysis, plots, "
                                   "widgets, answers, checks, models",
}


def measure(stmt: str, runs: int = 5) -> float:
    times = [float(subprocess.run([sys.executable, "-c", SNIPPET.format(stmt=stmt)],
                                  capture_output=True, text=True, check=True).stdout)
             for _ in range(runs)]
    return statistics.median(times)


if __name__ == "__main__":
    for name, stmt in CASES.items():
        print(f"{name}: {measure(stmt) * 1e3:.0f} ms")
