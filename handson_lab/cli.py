"""The ``handson-lab`` console command.

``handson-lab key [NOTEBOOK ...] [--out DIR]`` executes the solution notebooks (copies in memory:
the files on disk are never written) and writes the answer key from what they record.
"""

from __future__ import annotations

import argparse
import os
import re
import sys
import tempfile
from pathlib import Path

from . import answers

_MODULE = re.compile(r"^0?([1-6])_")


def default_notebooks() -> list[Path]:
    """``notebooks/*.ipynb`` of the checkout this package runs from (or of the working dir)."""
    for root in (Path.cwd(), Path(__file__).resolve().parents[1]):
        found = sorted((root / "notebooks").glob("[0-9]*.ipynb"))
        if found:
            return found
    return []


def module_of(path: Path) -> str | None:
    """``"m1"`` for ``01_motion_control.ipynb``; ``None`` if the name does not say."""
    m = _MODULE.match(path.name)
    return f"m{m.group(1)}" if m else None


def execute(path: Path, *, timeout: int = 600) -> list[str]:
    """Execute a notebook headless in its own folder, raising on the first failing cell.

    Returns what the cells wrote to stderr (warnings, mostly): a solution notebook should
    write nothing there.
    """
    try:
        import nbformat
        from nbclient import NotebookClient
    except ImportError:  # pragma: no cover - depends on the install
        raise SystemExit("the key command needs nbclient: pip install 'handson-lab[key]'")
    nb = nbformat.read(path, as_version=4)
    client = NotebookClient(nb, timeout=timeout, kernel_name="python3",
                            resources={"metadata": {"path": str(path.parent)}})
    client.execute()
    return [f"{path.name}, cell {i}: {out.get('text', '').strip()}"
            for i, cell in enumerate(nb.cells) if cell.cell_type == "code"
            for out in cell.get("outputs", [])
            if out.get("output_type") == "stream" and out.get("name") == "stderr"]


def build_key(notebooks: list[Path], out: Path, *, timeout: int = 600
              ) -> tuple[list[answers.Answer], list[str]]:
    """Execute ``notebooks``, collect what they record, write the key into ``out``.

    Returns the answers and the notebooks' stderr lines."""
    with tempfile.TemporaryDirectory() as tmp:
        log = Path(tmp) / "answers.jsonl"
        log.touch()
        env_before = {k: os.environ.get(k) for k in (answers.ANSWERS_ENV,
                                                     "HANDSON_LAB_HEADLESS")}
        os.environ[answers.ANSWERS_ENV] = str(log)
        os.environ["HANDSON_LAB_HEADLESS"] = "1"
        stderr: list[str] = []
        try:
            for nb in notebooks:
                print(f"executing {nb} ...", flush=True)
                stderr += execute(nb, timeout=timeout)
        finally:
            for k, v in env_before.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v
        import json

        latest: dict[str, answers.Answer] = {}
        for line in log.read_text(encoding="utf-8").splitlines():
            if line.strip():
                a = answers.Answer(**json.loads(line))
                latest[a.key] = a
    recs = list(latest.values())
    paths = answers.write_key(recs, out)
    for p in paths.values():
        print(f"wrote {p}")
    return recs, stderr


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="handson-lab", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    k = sub.add_parser("key", help="execute the solution notebooks and write the answer key")
    k.add_argument("notebooks", nargs="*", type=Path,
                   help="notebooks to execute (default: notebooks/[0-9]*.ipynb)")
    k.add_argument("--out", type=Path, default=Path("answer-key"),
                   help="output folder (default: ./answer-key)")
    k.add_argument("--timeout", type=int, default=600, help="per-cell timeout, s")
    args = parser.parse_args(argv)

    notebooks = args.notebooks or default_notebooks()
    if not notebooks:
        parser.error("no notebooks given and none found in ./notebooks")
    for nb in notebooks:
        if not nb.is_file():
            parser.error(f"no such notebook: {nb}")
    recs, stderr = build_key([nb.resolve() for nb in notebooks], args.out, timeout=args.timeout)
    for line in stderr:
        print(f"stderr: {line}", file=sys.stderr)
    modules = {m for m in map(module_of, notebooks) if m}
    missing = answers.missing_keys(recs, sorted(modules))
    if missing:
        print("missing from the answer key: " + ", ".join(missing), file=sys.stderr)
        return 1
    print(f"{len(recs)} results from {len(notebooks)} notebook(s)")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
