"""Running notebooks the grader does not trust: own kernel, fresh folder, limits, data only back.

:func:`run_notebooks` executes each submission in a kernel of its own, started with nbclient by
one of ``jobs`` worker processes (``python -m handson_lab.sandbox``), in a fresh temporary
folder:

* **Folder.** ``<tmp>/notebooks/submission.ipynb`` with the course's data files copied to
  ``<tmp>/data`` (the notebooks read ``../data/...``); the kernel's working directory is
  ``<tmp>/notebooks``; ``HOME`` and ``TMPDIR`` are inside ``<tmp>``. The folder is deleted after
  the run.
* **Environment.** Scrubbed: ``PATH``, ``HOME``, ``TMPDIR``, locale, ``MPLBACKEND=Agg``,
  ``HANDSON_LAB_HEADLESS=1``, one thread for the maths libraries (``--jobs`` shares the cores
  fairly), and ``HANDSON_LAB_ANSWERS`` naming the records file in ``<tmp>``. Nothing names the
  answer key, which the worker never sees: the comparison happens in the grader's process
  (:mod:`handson_lab.grading`).
* **Limits.** Each cell has ``cell_timeout`` seconds (the kernel is interrupted when it runs
  over, and killed if it does not answer), the notebook ``notebook_timeout`` in all once its
  kernel has started (which may take :data:`STARTUP_TIMEOUT`), and a cell
  may write ``max_output`` characters (then ``print`` fails in it, from an IPython startup file,
  and the worker interrupts a cell that sends more by other means). A failing cell does not stop
  the next; a dead kernel stops the run. Outputs are not kept, only each cell's status and
  error. As a last resort the grader kills the worker and the kernel's process group.
* **Records.** What the notebook recorded is read back from the records file as data only:
  a key and a JSON value (number, ``"inf"``, ``{"re", "im"}``, lists), the last one per key.
  The file is opened without following links and read up to a size cap.

This keeps the grader responsive and the verdicts out of the submission's reach; it is not a
security sandbox. The kernel runs as the grader's user and can read what that user can (see the
README's section for instructors).

See Also
--------
handson_lab.grading : verdicts from these runs.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import stat
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Iterable

__all__ = ["Limits", "CellRun", "Run", "run_notebooks", "read_records", "kernel_env"]

#: How long the kernel gets to start, s (nbclient's default).
STARTUP_TIMEOUT = 60
#: A kernel interrupted after a timeout must answer a trivial cell within this, s.
PROBE_TIMEOUT = 3
#: At most this much of the records file is read, bytes.
MAX_RECORDS = 2_000_000


@dataclass(frozen=True)
class Limits:
    """What one submission may take: seconds per cell and per notebook, output per cell."""

    cell_timeout: float = 60.0
    notebook_timeout: float = 600.0
    max_output: int = 10_000_000

    def __post_init__(self):
        for name in ("cell_timeout", "notebook_timeout", "max_output"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, not {getattr(self, name)!r}")


@dataclass
class CellRun:
    """How one code cell ran.

    ``status`` is ``ok``, ``error``, ``timeout``, ``output limit``, ``kernel died`` or
    ``not run``; ``ename``/``evalue`` are the error's type and message (shortened).
    """

    index: int
    status: str
    ename: str = ""
    evalue: str = ""
    seconds: float = 0.0


@dataclass
class Run:
    """One submission's run: cell statuses, what it recorded, what went wrong around it."""

    notebook: str
    cells: list[CellRun] = field(default_factory=list)
    records: dict[str, Any] = field(default_factory=dict)
    problems: list[str] = field(default_factory=list)
    stopped: str = ""
    seconds: float = 0.0

    def cell(self, index: int) -> CellRun | None:
        """The run of code cell ``index`` (its position in the notebook), if it is a code cell."""
        return next((c for c in self.cells if c.index == index), None)


# --- the grader's side ----------------------------------------------------------------------

def kernel_env(sandbox: Path, records: Path) -> dict[str, str]:
    """The whole environment of a submission's kernel (nothing from the grader's)."""
    home, tmp = sandbox / "home", sandbox / "tmp"
    one = "1"
    return {
        "PATH": os.pathsep.join([str(Path(sys.executable).parent), "/usr/bin", "/bin"]),
        "HOME": str(home), "TMPDIR": str(tmp), "LANG": "C.UTF-8", "LC_ALL": "C.UTF-8",
        "MPLBACKEND": "Agg", "MPLCONFIGDIR": str(home / ".matplotlib"),
        "HANDSON_LAB_HEADLESS": one, "HANDSON_LAB_ANSWERS": str(records),
        "PYTHONNOUSERSITE": one, "PYTHONDONTWRITEBYTECODE": one,
        "OMP_NUM_THREADS": one, "OPENBLAS_NUM_THREADS": one, "MKL_NUM_THREADS": one,
    }


def _font_cache() -> list[Path]:
    """Matplotlib's font list, copied into each sandbox so that no kernel rebuilds it."""
    try:
        import matplotlib

        return sorted(Path(matplotlib.get_cachedir()).glob("fontlist-*.json"))
    except Exception:  # pragma: no cover - matplotlib is a dependency
        return []


#: IPython startup file of the sandbox: ``print`` fails once a cell has written ``{limit}``
#: characters. The kernel buffers a flood into messages of 100 MB and more before the worker
#: sees any of it, so the limit must act in the kernel; the worker counts too, in case the
#: submission undoes this.
_OUTPUT_LIMIT = """\
def _handson_output_limit(limit={limit}):
    import sys
    from IPython import get_ipython

    class OutputLimit(Exception):
        pass

    written = [0]

    def cap(stream):
        write = stream.write

        def capped(text):
            written[0] += len(text)
            if written[0] > limit:
                raise OutputLimit(f"the cell wrote more than {{limit}} bytes")
            return write(text)

        stream.write = capped

    cap(sys.stdout)
    cap(sys.stderr)
    get_ipython().events.register("pre_run_cell", lambda *args: written.__setitem__(0, 0))


_handson_output_limit()
del _handson_output_limit
"""


def _prepare(path: Path, data_dir: Path | None, fonts: list[Path], limits: Limits
             ) -> tuple[Path, Path, Path]:
    sandbox = Path(tempfile.mkdtemp(prefix="handson-sub-"))
    nbdir = sandbox / "notebooks"
    startup = sandbox / "home" / ".ipython" / "profile_default" / "startup"
    for d in (nbdir, sandbox / "home" / ".matplotlib", sandbox / "tmp", startup):
        d.mkdir(parents=True)
    (startup / "00-handson-output-limit.py").write_text(
        _OUTPUT_LIMIT.format(limit=int(limits.max_output)), encoding="utf-8")
    shutil.copyfile(path, nbdir / "submission.ipynb")
    if data_dir is not None and data_dir.is_dir():
        (sandbox / "data").mkdir()
        for f in data_dir.iterdir():
            if f.is_file() and not f.is_symlink():
                shutil.copyfile(f, sandbox / "data" / f.name)
    for f in fonts:
        shutil.copyfile(f, sandbox / "home" / ".matplotlib" / f.name)
    records = sandbox / "records.jsonl"
    records.touch()
    return sandbox, nbdir, records


def _read_capped(path: Path, cap: int) -> tuple[bytes, bool]:
    """At most ``cap`` bytes of a regular file, not following links; ``(data, truncated)``."""
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_NONBLOCK", 0))
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            raise OSError(f"{path.name} is not a regular file")
        chunks, size = [], 0
        while size <= cap:
            chunk = os.read(fd, min(65536, cap + 1 - size))
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
        data = b"".join(chunks)
        return data[:cap], len(data) > cap
    finally:
        os.close(fd)


def _valid_value(v, depth: int = 0) -> bool:
    if depth > 3:
        return False
    if isinstance(v, bool):
        return False
    if isinstance(v, (int, float)):
        return v == v  # not NaN
    if v in ("inf", "-inf"):
        return True
    if isinstance(v, dict):
        return set(v) == {"re", "im"} and all(_valid_value(v[k], depth + 1) for k in v)
    if isinstance(v, list):
        return len(v) <= 10_000 and all(_valid_value(x, depth + 1) for x in v)
    return False


def read_records(path: Path, cap: int = MAX_RECORDS) -> tuple[dict[str, Any], list[str]]:
    """``({key: value}, problems)`` from a records file (JSON lines), as data only.

    Only ``key`` and ``value`` of each line are read; a key must look like ``m1.name`` and a
    value like :func:`handson_lab.answers.record` writes it. The last value of a key wins.
    """
    from .answers import KEY_PATTERN

    problems: list[str] = []
    try:
        data, truncated = _read_capped(path, cap)
    except OSError as exc:
        return {}, [f"the records could not be read: {exc}"]
    if truncated:
        problems.append(f"the records file is over {cap} bytes: the rest was ignored")
    records: dict[str, Any] = {}
    bad = 0
    for line in data.decode("utf-8", errors="replace").splitlines():
        if not line.strip():
            continue
        try:
            d = json.loads(line)
            key, value = d["key"], d["value"]
            if not (isinstance(key, str) and KEY_PATTERN.match(key) and _valid_value(value)):
                raise ValueError
        except (ValueError, KeyError, TypeError, RecursionError):
            bad += 1
            continue
        records.pop(key, None)  # keep recording order: the last record of a key counts
        records[key] = value
    if bad:
        problems.append(f"{bad} unreadable record line(s) ignored")
    return records, problems


def _kill_group(pgid: int) -> None:
    try:
        os.killpg(pgid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError, OSError):
        pass


def _finish(job: "_Job", seconds: float, killed: str, log: str) -> Run:
    run = Run(str(job.path), seconds=seconds)
    try:
        data, _ = _read_capped(job.result, 5_000_000)
        result = json.loads(data)
        run.cells = [CellRun(**c) for c in result["cells"]]
        run.problems += result["problems"]
        run.stopped = result["stopped"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        if not killed:
            run.problems.append(f"the grader's worker failed ({exc}): {log}")
            run.stopped = "the grader's worker failed"
    if killed:
        run.stopped = killed
        run.problems.append(killed)
    run.records, problems = read_records(job.records)
    run.problems += problems
    shutil.rmtree(job.sandbox, onerror=_force_remove)
    return run


def _force_remove(func, path, exc_info):
    try:
        os.chmod(os.path.dirname(path), 0o700)
        os.chmod(path, 0o700)
        func(path)
    except OSError:
        pass


def run_notebooks(paths: Iterable[Path], *, limits: Limits = Limits(), jobs: int = 1,
                  data_dir: Path | None = None, progress=None) -> list[Run]:
    """Execute each notebook in its own kernel and sandbox, ``jobs`` at a time.

    Parameters
    ----------
    paths : iterable of Path
        The notebooks (submissions). They are copied; the files are never written.
    limits : Limits
        Time and output limits of each run.
    jobs : int
        How many run at once (each takes one core while it computes).
    data_dir : Path, optional
        Folder whose files are copied into the sandbox's ``data/``.
    progress : callable, optional
        Called with each finished :class:`Run`.

    Returns
    -------
    list of Run
        In the order of ``paths``.
    """
    paths = [Path(p) for p in paths]
    if jobs < 1:
        raise ValueError(f"jobs must be >= 1, not {jobs}")
    fonts = _font_cache()
    private_root = Path(tempfile.mkdtemp(prefix="handson-grade-"))
    hard_limit = _hard_limit(limits)
    results: list[Run | None] = [None] * len(paths)
    pending = list(range(len(paths)))
    workers = [_Worker(private_root / f"worker-{w}") for w in range(min(jobs, len(paths)))]
    try:
        while pending or any(w.job for w in workers):
            for w in workers:
                if w.job is None and pending:
                    k = pending.pop(0)
                    w.submit(k, _Job(k, paths[k], private_root, limits, data_dir, fonts))
            time.sleep(0.02)
            for w in workers:
                if w.job is None:
                    continue
                job, elapsed = w.job, time.monotonic() - w.started
                killed = ""
                if not job.result.exists():
                    if w.alive() and elapsed < hard_limit:
                        continue
                    if w.alive():
                        killed = f"the run was killed after {elapsed:.0f} s (the grader's limit)"
                    w.kill()
                results[job.k] = _finish(job, elapsed, killed, w.log_tail())
                w.job = None
                if progress:
                    progress(results[job.k])
    finally:
        for w in workers:
            if w.job is not None:
                w.kill()
                shutil.rmtree(w.job.sandbox, ignore_errors=True)
            w.close()
        shutil.rmtree(private_root, ignore_errors=True)
    return results


def _hard_limit(limits: Limits) -> float:
    """Seconds after which the grader kills a worker: the limits, the kernel's start, a margin."""
    return limits.notebook_timeout + STARTUP_TIMEOUT + 4 * PROBE_TIMEOUT + 30


def _worker_command() -> list[str]:
    return [sys.executable, "-m", "handson_lab.sandbox"]


class _Job:
    """One submission's sandbox and the grader's private files for it."""

    def __init__(self, k: int, path: Path, private_root: Path, limits: Limits, data_dir,
                 fonts):
        self.k, self.path = k, path
        self.sandbox, nbdir, self.records = _prepare(path, data_dir, fonts, limits)
        self.private = private_root / f"job-{k}"
        self.private.mkdir()
        self.result = self.private / "result.json"
        self.pgid_file = self.private / "kernel.pgid"
        self.file = self.private / "job.json"
        self.file.write_text(json.dumps({
            "notebook": str(nbdir / "submission.ipynb"), "cwd": str(nbdir),
            "env": kernel_env(self.sandbox, self.records), "result": str(self.result),
            "pgid_file": str(self.pgid_file), "limits": asdict(limits)}), encoding="utf-8")


class _Worker:
    """A worker process that runs jobs one after another, each with its own kernel.

    It reads job files from its stdin and writes each job's result file; the grader kills it
    (and the kernel's process group) when a job runs over, and starts another for the next.
    Reusing the process saves its start-up (nbclient and ZeroMQ take a second to import).
    """

    def __init__(self, home: Path):
        self.home = home
        (home / "runtime").mkdir(parents=True)
        self.proc: subprocess.Popen | None = None
        self.job: _Job | None = None
        self.started = 0.0

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def submit(self, k: int, job: _Job) -> None:
        if not self.alive():
            env = {"PATH": os.environ.get("PATH", "/usr/bin:/bin"), "HOME": str(self.home),
                   "LANG": "C.UTF-8", "JUPYTER_RUNTIME_DIR": str(self.home / "runtime"),
                   "PYTHONNOUSERSITE": "1", "JUPYTER_PLATFORM_DIRS": "1"}
            with open(self.home / "worker.log", "ab") as log:
                self.proc = subprocess.Popen(_worker_command(), cwd=self.home, env=env,
                                             stdin=subprocess.PIPE, stdout=subprocess.DEVNULL,
                                             stderr=log, start_new_session=True)
        self.job, self.started = job, time.monotonic()
        try:
            self.proc.stdin.write(f"{job.file}\n".encode())
            self.proc.stdin.flush()
        except OSError:  # it died just now: the next poll sees no result and a dead worker
            pass

    def kill(self) -> None:
        """Kill the worker, the current job's kernel and what the kernel started."""
        if self.job is not None:
            try:
                _kill_group(int(self.job.pgid_file.read_text()))
            except (OSError, ValueError):
                pass
        if self.proc is not None:
            _kill_group(self.proc.pid)
            self.proc.wait()
            self.proc = None

    def log_tail(self) -> str:
        try:
            return _read_capped(self.home / "worker.log", 10**6)[0][-500:].decode(
                "utf-8", "replace").strip()
        except OSError:
            return ""

    def close(self) -> None:
        if self.proc is None:
            return
        try:
            self.proc.stdin.close()
            self.proc.wait(timeout=10)
        except (OSError, subprocess.TimeoutExpired):
            self.kill()


# --- the worker's side ----------------------------------------------------------------------

def _output_size(content: dict) -> int:
    size = len(content.get("text", "")) + len(content.get("evalue", ""))
    for v in (content.get("data") or {}).values():
        size += len(v) if isinstance(v, str) else len(json.dumps(v))
    return size + sum(len(line) for line in content.get("traceback", []))


def _client_class():
    from nbclient import NotebookClient
    from nbclient.util import ensure_async

    class Client(NotebookClient):
        """nbclient that keeps no outputs, counts their size and notes timeouts."""

        def output(self, outs, msg, display_id, cell_index):
            self.output_bytes += _output_size(msg["content"])
            if self.output_bytes > self.max_output and not self.flooded:
                self.flooded = True
                import asyncio

                asyncio.ensure_future(ensure_async(self.km.interrupt_kernel()))
            return None

        async def _async_handle_timeout(self, timeout, cell=None):
            self.timed_out = True
            return await super()._async_handle_timeout(timeout, cell)

    return Client


def _short(text: str, n: int = 300) -> str:
    text = " ".join(str(text).split())
    return text if len(text) <= n else text[:n - 1] + "…"


def _work(job: dict) -> dict:
    """Run the job's notebook; return the result document (cells, problems, stopped)."""
    import nbformat
    from nbclient.exceptions import DeadKernelError

    limits = Limits(**job["limits"])
    result = {"cells": [], "problems": [], "stopped": ""}
    try:
        nb = nbformat.read(job["notebook"], as_version=4)
    except Exception as exc:
        result["problems"].append(f"not a readable notebook: {_short(exc)}")
        result["stopped"] = "the notebook could not be read"
        return result
    code = [(i, c) for i, c in enumerate(nb.cells)
            if c.get("cell_type") == "code" and str(c.get("source", "")).strip()]
    replies: dict[int, dict] = {}
    budget = {"timeout": limits.cell_timeout}
    client = _client_class()(
        nb, kernel_name="python3", allow_errors=True, interrupt_on_timeout=True,
        error_on_timeout={"ename": "Timeout", "evalue": "the cell ran over its time limit",
                          "traceback": []},
        timeout_func=lambda cell: budget["timeout"], iopub_timeout=2,
        startup_timeout=STARTUP_TIMEOUT, store_widget_state=False, record_timing=False,
        shutdown_kernel="immediate",
        on_cell_executed=lambda cell, cell_index, execute_reply: replies.__setitem__(
            cell_index, (execute_reply or {}).get("content", {})))
    client.max_output, client.output_bytes, client.flooded, client.timed_out = (
        limits.max_output, 0, False, False)
    pgid = None
    try:
        with client.setup_kernel(env=job["env"], cwd=job["cwd"]):
            pgid = client.km.provisioner.pgid or client.km.provisioner.pid
            Path(job["pgid_file"]).write_text(str(pgid))
            deadline = time.monotonic() + limits.notebook_timeout  # from the kernel's start
            for i, cell in code:
                if result["stopped"]:
                    result["cells"].append(asdict(CellRun(i, "not run")))
                    continue
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    result["stopped"] = (f"the notebook ran over its time limit "
                                         f"({limits.notebook_timeout:g} s)")
                    result["cells"].append(asdict(CellRun(i, "not run")))
                    continue
                budget["timeout"] = max(0.5, min(limits.cell_timeout, remaining))
                client.output_bytes, client.flooded, client.timed_out = 0, False, False
                t0 = time.monotonic()
                run = CellRun(i, "ok")
                try:
                    client.execute_cell(cell, i)
                    reply = replies.pop(i, {})
                    if client.flooded or reply.get("ename") == "OutputLimit":
                        run.status, run.ename = "output limit", "OutputLimit"
                        run.evalue = f"the cell wrote more than {limits.max_output} bytes"
                    elif client.timed_out:
                        run.status, run.ename = "timeout", "Timeout"
                        run.evalue = f"the cell ran over {budget['timeout']:.3g} s"
                    elif reply.get("status") == "error":
                        run.status = "error"
                        run.ename = _short(reply.get("ename", ""), 80)
                        run.evalue = _short(reply.get("evalue", ""))
                except DeadKernelError:
                    run.status, run.ename = "kernel died", "DeadKernelError"
                    run.evalue = "the kernel died while running this cell"
                    result["stopped"] = "the kernel died"
                run.seconds = round(time.monotonic() - t0, 3)
                result["cells"].append(asdict(run))
                if run.status in ("timeout", "output limit") and not _responsive(client,
                                                                                 budget):
                    _kill_group(pgid)
                    result["stopped"] = ("the kernel did not stop when interrupted, so it "
                                         "was killed")
    except Exception as exc:  # the kernel did not start, or the client failed
        if not result["stopped"]:
            result["problems"].append(f"the run failed: {type(exc).__name__}: {_short(exc)}")
            result["stopped"] = "the run failed"
        done = {c["index"] for c in result["cells"]}
        result["cells"] += [asdict(CellRun(i, "not run")) for i, _ in code if i not in done]
    finally:
        if pgid:
            _kill_group(pgid)  # whatever the submission started in the kernel's group
    return result


def _responsive(client, budget) -> bool:
    """Whether an interrupted kernel runs a trivial cell again within :data:`PROBE_TIMEOUT`."""
    import nbformat
    from nbclient.exceptions import DeadKernelError

    budget["timeout"] = PROBE_TIMEOUT
    client.timed_out = False
    probe = nbformat.v4.new_code_cell("pass")
    client.nb.cells.append(probe)  # execute_cell writes the cell back at its index
    try:
        client.execute_cell(probe, len(client.nb.cells) - 1)
    except DeadKernelError:
        return False
    finally:
        client.nb.cells.pop()
    return not client.timed_out


def _do(job_file: str) -> None:
    job = json.loads(Path(job_file).read_text(encoding="utf-8"))
    result = _work(job)
    tmp = Path(job["result"] + ".tmp")
    tmp.write_text(json.dumps(result), encoding="utf-8")
    os.replace(tmp, job["result"])


def _main(argv: list[str]) -> int:
    """The worker: run the job files named on the command line, or on stdin, one per line."""
    for job_file in argv or (line.strip() for line in sys.stdin):
        if job_file:
            _do(job_file)
    return 0


if __name__ == "__main__":  # the worker process
    sys.exit(_main(sys.argv[1:]))
