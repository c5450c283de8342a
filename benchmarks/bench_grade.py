"""Grading time: N submissions of a module graded with --jobs J; what the sandbox costs.

Two bars. Grading 30 submissions of Module 1 with ``--jobs 2`` takes at most 1.2 × the ideal,
the sum of single runs / 2, where a single run is one submission graded alone (``--jobs 1``: a
worker, a kernel in its sandbox, the comparison); and at most 1.2 × (30 × one headless run of
the notebook) / 2, one headless run being the key command's run of the same notebook
(``cli.build_key``: nbclient, kernel start included), as ``bench_notebooks.py`` measures it.
And the sandbox (bubblewrap) costs at most 1 s a submission: one submission graded alone in a
sandbox against without one (``confine=False``), in turns, ``--repeat`` pairs (the ideal uses the
best sandboxed run, the cost the median of the pairs' differences). The submissions are
copies of the solution notebook (each must get full marks), graded by
``handson_lab.grading.grade`` as ``handson-lab grade`` does.

    python benchmarks/bench_grade.py                      # Module 1, 30 submissions, 2 jobs
    python benchmarks/bench_grade.py --fixture --n 10     # the tests' small fixture notebook
"""

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import nbformat
import numpy as np

from handson_lab import answers, grading, student
from handson_lab.cli import build_key

ROOT = Path(__file__).resolve().parents[1]


def _bwrap_start(repeat: int = 5) -> float:
    """Seconds bubblewrap takes to set up a submission's sandbox and run /bin/true in it."""
    import subprocess

    from handson_lab import bubblewrap

    with tempfile.TemporaryDirectory() as tmp:
        root, sockets = Path(tmp) / "root", Path(tmp) / "sockets"
        for d in (root / "notebooks", root / "tmp", sockets):
            d.mkdir(parents=True)
        os.chmod(tmp, 0o711)
        bubblewrap.give_to_sandbox(root, root / "notebooks", root / "tmp", sockets)
        cmd = bubblewrap.command(["/bin/true"], root=root, sockets=sockets, env={},
                                 data=ROOT / "data")
        best = float("inf")
        for _ in range(repeat):
            t = time.perf_counter()
            subprocess.run(cmd, check=True)
            best = min(best, time.perf_counter() - t)
    return best


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=30, help="number of submissions")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--notebook", type=Path, default=ROOT / "notebooks" /
                        "01_motion_control.ipynb")
    parser.add_argument("--repeat", type=int, default=3,
                        help="pairs of single runs, with and without the sandbox")
    parser.add_argument("--fixture", action="store_true",
                        help="use tests/fixtures/fixture_motor.ipynb (filled-in student edition)")
    args = parser.parse_args(argv)
    os.environ["HANDSON_LAB_HEADLESS"] = "1"
    solution = ROOT / "tests" / "fixtures" / "fixture_motor.ipynb" if args.fixture \
        else args.notebook
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        t0 = time.perf_counter()
        build_key([solution], tmp / "key")
        one = time.perf_counter() - t0
        key, by_hand = answers.read_key(tmp / "key" / "answer-key.json")
        nb = nbformat.read(solution, as_version=4)
        if args.fixture:
            nb = student.fill_in(student.student_edition(nb, source_name=solution.name), nb)
        subs = []
        for k in range(args.n):
            subs.append(tmp / f"{solution.stem}-{k:02d}.ipynb")
            nbformat.write(nb, subs[-1])
        def timed(paths, jobs, confine=True):
            t = time.perf_counter()
            got = grading.grade(paths, tmp / "grades", answers=key, by_hand=by_hand,
                                jobs=jobs, data_dir=ROOT / "data", confine=confine)
            return time.perf_counter() - t, got

        # With and without the sandbox in turns, so that a change of the machine's load
        # during the runs falls on both alike; the cost is the median of the paired differences.
        pairs = [(timed(subs[:1], 1, True)[0], timed(subs[:1], 1, False)[0])
                 for _ in range(args.repeat)]
        alone = {True: min(p[0] for p in pairs), False: min(p[1] for p in pairs)}
        cost = float(np.median([p[0] - p[1] for p in pairs]))
        wall, reports = timed(subs, args.jobs)
    full = sum(r.points == r.out_of > 0 for r in reports)
    for r in reports:
        for v in r.verdicts:
            if v.verdict not in ("right", "alternative", "by hand"):
                print(f"{r.submission.name}: {v.key} {v.verdict} {v.got} (expected "
                      f"{v.expected}) {v.detail}")
    bar = 1.2 * args.n * one / args.jobs
    print(f"one headless run of {solution.name} (kernel start included): {one:.1f} s")
    print(f"grading {args.n} submissions with --jobs {args.jobs}: {wall:.1f} s "
          f"({wall / args.n:.2f} s per submission; {full} of {args.n} with full marks)")
    print(f"bar 1.2 x {args.n} x {one:.1f} s / {args.jobs} = {bar:.1f} s: "
          f"measured / bar = {wall / bar:.2f}")
    ideal = args.n * alone[True] / args.jobs
    print(f"one submission graded alone in its sandbox: {alone[True]:.1f} s; ideal "
          f"{args.n} x {alone[True]:.1f} s / {args.jobs} = {ideal:.1f} s: measured / ideal = "
          f"{wall / ideal:.2f} (bar 1.2)")
    print(f"without the sandbox: {alone[False]:.1f} s; the sandbox costs {cost:+.2f} s a "
          f"submission (bar 1 s; median of {args.repeat} paired runs, with and without in "
          f"turns; differences " + ", ".join(f"{a - b:+.1f}" for a, b in pairs) + " s)")
    print(f"making one sandbox (bwrap running /bin/true in it): {_bwrap_start() * 1e3:.0f} ms")
    return 0 if full == args.n else 1


if __name__ == "__main__":
    sys.exit(main())
