"""Latency in the browser: key press to the new image in the page, per slider and checkbox.

JupyterLab runs each notebook in headless Chromium, driven by the browser tests' harness
(``tests_browser/harness.py``). For every slider of every gain panel: 2 warm-up presses, then
25 timed arrow-key presses (rightwards, turning back at the end of the range); for every
checkbox, 2 warm-up presses and 10 timed presses of the space bar. Each is timed in the page
from the keydown event to the moment every image of the panel has been replaced, loaded and is
about to be painted (the next animation frame), kernel round trip and PNG rendering included.
The panel settles between presses. Goal: median <= 100 ms, max <= 150 ms per control.

Prints the figures; asserts nothing. Without Chromium it says so and stops.
"""

import os
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests_browser"))

import harness  # noqa: E402

WARMUP, MOVES = 2, 25
CHECKBOX_PRESSES = 10  # an even number: each box ends as it began
GOAL_MEDIAN_MS, GOAL_MAX_MS = 100.0, 150.0


def latencies(session, cell, k, checkbox=False, warmup=WARMUP):
    """Timed presses of slider ``k`` (arrow keys, turning back at the end of its range) or of
    checkbox ``k`` (the space bar, back and forth: each press switches its block)."""
    times, splits, key = [], [], " " if checkbox else "ArrowRight"
    while len(times) < (CHECKBOX_PRESSES if checkbox else MOVES):
        if not checkbox:
            state = session.slider_state(cell, k)
            if key == "ArrowRight" and state["now"] >= state["max"] - 1e-12:
                key = "ArrowLeft"
            elif key == "ArrowLeft" and state["now"] <= state["min"] + 1e-12:
                key = "ArrowRight"
        session.settle(cell)
        time.sleep(0.1)
        ms = session.timed_press(cell, k, key, checkbox=checkbox)
        if ms is None:
            raise harness.HarnessError(f"no new image after a press on "
                                       f"{'checkbox' if checkbox else 'slider'} {k} of the "
                                       f"panel in cell {cell}")
        if warmup:
            warmup -= 1
        else:
            times.append(ms)
            splits.append(session.last_split)
    return times, splits


def main():
    try:
        harness.chromium_path()
        import playwright  # noqa: F401  (make bench installs it: the browser extra)
    except (harness.HarnessError, ImportError) as exc:
        print(f"skipped: {exc}")
        return
    rows = []
    print(f"load average at start: {os.getloadavg()[0]:.2f} (2 cores)", flush=True)
    with harness.LabServer() as lab, harness.Browser() as browser:
        for nb in harness.notebooks_to_test():
            session = harness.NotebookSession(lab, browser, nb)
            try:
                session.open()
                session.run_all()
                panels = session.panels()
                if not panels:
                    errors = harness.check_outputs(session.cells(), "runs")
                    print(f"{nb.stem}: no gain panel on the page"
                          + (f" ({len(errors)} problems, first: {errors[0]})"[:300]
                             if errors else ""), flush=True)
                for n, cell in enumerate(panels, 1):
                    session.panel_root(cell).scroll_into_view_if_needed()
                    controls = ([(k, label, False) for k, label in
                                 enumerate(session.slider_labels(cell))]
                                + [(k, f"[{label.strip()}]", True) for k, label in
                                   enumerate(session.checkbox_labels(cell))])
                    for k, label, box in controls:
                        t, splits = latencies(session, cell, k, checkbox=box)
                        med, mx = statistics.median(t), max(t)
                        trip = statistics.median(a for a, _ in splits)
                        paint = statistics.median(b for _, b in splits)
                        ok = med <= GOAL_MEDIAN_MS and mx <= GOAL_MAX_MS
                        rows.append((nb.stem, n, label, med, mx, ok))
                        print(f"{nb.stem} panel {n} (cell {cell}) "
                              f"{'checkbox' if box else 'slider'} {label}: {len(t)} key "
                              f"presses, key press to new image: median {med:.0f} ms, "
                              f"90th percentile {statistics.quantiles(t, n=10)[-1]:.0f} ms, "
                              f"max {mx:.0f} ms (goal: median <= {GOAL_MEDIAN_MS:.0f} ms, "
                              f"max <= {GOAL_MAX_MS:.0f} ms: {'met' if ok else 'MISSED'}); "
                              f"medians of the parts: {trip:.0f} ms until the new PNG is in the "
                              f"page, {paint:.0f} ms to decode and paint it", flush=True)
            finally:
                session.close()
    print(f"load average at end: {os.getloadavg()[0]:.2f}")
    if rows:
        missed = [r for r in rows if not r[5]]
        print(f"browser latency: {len(rows) - len(missed)} of {len(rows)} sliders and "
              f"checkboxes meet the goal"
              + ("" if not missed else "; missed: " + ", ".join(f"{r[0]} panel {r[1]} {r[2]}"
                                                                 for r in missed)))


if __name__ == "__main__":
    main()
