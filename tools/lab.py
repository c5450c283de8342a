"""Start JupyterLab on the course, without friction (what ``make lab`` runs).

* The course's Jupyter settings (``jupyter-config/``: JupyterLab's news and update check off)
  come first on ``JUPYTER_CONFIG_PATH``; the user's own settings still apply beneath them.
* Where no browser can open (no ``DISPLAY``/``WAYLAND_DISPLAY`` on Linux: a server, a container,
  an SSH session) JupyterLab is told ``--no-browser`` instead of trying one.
* Once the server is up, its URL with the token is printed on a line of its own, after
  JupyterLab's log, to paste into a browser.
* ``--allow-root`` when run as root (Jupyter refuses otherwise; containers often run as root).

Usage: ``python tools/lab.py [DIRECTORY] [JUPYTERLAB OPTIONS ...]`` (default directory
``notebooks``). Ctrl-C stops JupyterLab as usual.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / "jupyter-config"


def can_open_browser(env=os.environ, platform=sys.platform) -> bool:
    """Whether a graphical browser can open here (a display, or a platform that always has one;
    ``BROWSER`` set means the user chose one)."""
    if platform in ("darwin", "win32") or env.get("BROWSER"):
        return True
    return bool(env.get("DISPLAY") or env.get("WAYLAND_DISPLAY"))


def lab_command(args: list[str], env=os.environ, euid: int | None = None) -> list[str]:
    jupyter = str(Path(sys.executable).with_name("jupyter"))
    cmd = [jupyter, "lab", *(args or ["notebooks"])]
    if not can_open_browser(env) and "--no-browser" not in cmd:
        cmd.append("--no-browser")
    if (os.geteuid() if euid is None else euid) == 0 and "--allow-root" not in cmd:
        cmd.append("--allow-root")
    return cmd


def lab_env(env=os.environ) -> dict[str, str]:
    out = dict(env)
    out["JUPYTER_CONFIG_PATH"] = os.pathsep.join(
        [str(CONFIG)] + [p for p in env.get("JUPYTER_CONFIG_PATH", "").split(os.pathsep) if p])
    # Figures inline in the notebook; make exports MPLBACKEND=Agg for its other targets.
    out["MPLBACKEND"] = "module://matplotlib_inline.backend_inline"
    out.pop("HANDSON_LAB_HEADLESS", None)  # a person is at this screen: the sliders move
    # the panels' small matrices run slower and spikier on OpenBLAS's threads (on two cores a
    # slider's round trip: median 61 -> 54 ms, maximum 259 -> 92 ms with one thread)
    out.setdefault("OPENBLAS_NUM_THREADS", "1")
    return out


def server_info(pid: int, env: dict[str, str]) -> dict | None:
    """The running server's ``jpserver-<pid>.json`` (its URL and token), once it is written."""
    from jupyter_core.paths import jupyter_runtime_dir

    old = os.environ.copy()
    try:
        os.environ.update(env)
        runtime = Path(jupyter_runtime_dir())
    finally:
        os.environ.clear()
        os.environ.update(old)
    f = runtime / f"jpserver-{pid}.json"
    try:
        return json.loads(f.read_text())
    except (OSError, ValueError):
        return None


def main(argv: list[str]) -> int:
    env = lab_env()
    cmd = lab_command(argv, env)
    proc = subprocess.Popen(cmd, env=env)
    # Ctrl-C goes to JupyterLab (same terminal, same process group): it asks, then stops.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # Told to stop (make interrupted, the session closed): stop JupyterLab too, by its PID.
    for sig in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, lambda signum, _frame: proc.send_signal(signum))
    printed = False
    while proc.poll() is None:
        if not printed:
            info = server_info(proc.pid, env)
            if info and info.get("url"):
                time.sleep(1.0)  # let JupyterLab's start-up log go first
                url = f"{info['url'].rstrip('/')}/lab"
                if info.get("token"):
                    url += f"?token={info['token']}"
                how = ("opening it in your browser" if "--no-browser" not in cmd else
                       "no browser can open here: paste this URL into a browser on this machine")
                print(f"\nThe course is running in JupyterLab ({how}):\n\n    {url}\n\n"
                      "Stop it with Ctrl-C.\n", flush=True)
                printed = True
        try:
            proc.wait(timeout=0.5)
        except subprocess.TimeoutExpired:
            pass
    return proc.returncode


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
