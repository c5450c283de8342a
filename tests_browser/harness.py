"""Drive the course in JupyterLab, in headless Chromium, as a student uses it.

Used by the browser tests (``tests_browser/``, ``make test-browser``) and by the latency benchmark
(``benchmarks/bench_browser.py``). Nothing here downloads a browser: it drives Debian's
``chromium`` package (``/usr/bin/chromium``, or ``HANDSON_BROWSER_CHROMIUM``) through Playwright.

* :class:`LabServer` starts JupyterLab from this project's ``.venv`` on a free localhost port with
  a generated token. It serves *throw-away copies* of the notebooks, so JupyterLab's autosave can
  never write outputs into the committed ``notebooks/``; its configuration, settings, workspaces
  and runtime files live in a temporary directory too, beside the course's own ``jupyter-config/``
  (the one ``make lab`` uses). It is stopped by its own PID (and its kernels by theirs) on
  ``stop()``, at interpreter exit and on SIGTERM.
* :class:`Browser` launches Chromium with a fresh profile and the flags of :data:`CHROMIUM_ARGS`.
* :class:`NotebookSession` opens one notebook, runs all cells through the Run menu, and reads
  what is on the screen: cell outputs, rendered Markdown, widgets and images.
* :func:`check_notebook` runs every check and returns a :class:`NotebookReport` whose problems are
  grouped by check (:data:`CHECKS`), each naming the cell and what was seen.
"""

from __future__ import annotations

import atexit
import json
import os
import re
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.error
import urllib.request
from dataclasses import dataclass, field
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
OUT_DIR = REPO / "build" / "browser"
JUPYTER_CONFIG = REPO / "jupyter-config"  # the course's own settings (news off), as `make lab`
DEFAULT_CHROMIUM = "/usr/bin/chromium"

# The machine reaches no network but the package registries: nothing that phones home, no
# first-run UI, no component or sync traffic; a fresh profile per run (Browser).
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update",
                 "--disable-sync"]
VIEWPORT = {"width": 1280, "height": 900}

MAX_KEY_PRESSES = 50    # arrow presses to cross a slider's range (issue 7: "a few dozen")

# What each check looks at; a report groups its problems by these names.
CHECKS = {
    "runs": "every code cell ran; no cell shows an error or stderr output",
    "markdown": "exactly one H1; no literal #, ** or ` in headings or ** and ` in prose; "
                "math typeset; every Markdown cell rendered",
    "widgets": "every gain panel renders as widgets (no 'Loading widget', no 'Error displaying "
               "widget', no text repr) and says no error",
    "sliders": "every slider moves by keyboard and by mouse drag, and each move changes the "
               "panel's image; an arrow key crosses a slider's range in at most "
               f"{MAX_KEY_PRESSES} presses",
    "after-panels": "the cells after a panel run again without error once its sliders moved",
    "figures": "every figure's border is background: no tick label or text cut at the edge",
    "page": "no notification pop-up over the notebook; the committed notebook unchanged",
}
RUN_TIMEOUT_S = 240     # Run All of one notebook (the headless budget is 20 s)
MOVE_TIMEOUT_S = 20     # one slider move until the new image is in the page
QUIET_S = 1.5           # kernel idle this long after a move and no new image: none is coming

# Text a widget's Python repr starts with, when the page shows it instead of the widget.
_WIDGET_REPR = re.compile(r"^\s*(<handson_lab\.widgets\.\w+ object at|GainPanel\(|"
                          r"(VBox|HBox|Box|FloatSlider|FloatLogSlider|IntSlider|Image|HTML|"
                          r"Output|Label)\(children=|(FloatSlider|FloatLogSlider|IntSlider)\()")


class HarnessError(RuntimeError):
    """The harness itself could not do its job (no browser, the server did not start, ...)."""


def chromium_path() -> str:
    """Path of the Chromium to drive: ``$HANDSON_BROWSER_CHROMIUM`` or Debian's package."""
    path = os.environ.get("HANDSON_BROWSER_CHROMIUM", DEFAULT_CHROMIUM)
    if not (os.path.isfile(path) and os.access(path, os.X_OK)):
        raise HarnessError(
            f"no Chromium at {path}: install Debian's package (`apt-get install chromium`) or "
            "point HANDSON_BROWSER_CHROMIUM at a Chromium executable")
    return path


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# ----------------------------------------------------------------------------- the server

_LIVE_SERVERS: list["LabServer"] = []


def _stop_all_servers(*_):
    for server in list(_LIVE_SERVERS):
        server.stop()


atexit.register(_stop_all_servers)


def _on_sigterm(signum, frame):
    _stop_all_servers()
    raise KeyboardInterrupt(f"signal {signum}")  # pytest stops the session on it


class LabServer:
    """JupyterLab from this project's environment, on copies of the notebooks.

    Parameters
    ----------
    jupyter : path, optional
        The ``jupyter`` executable; default the one beside this Python (the project's ``.venv``).
    log_path : path, optional
        Where the server's output goes (default ``build/browser/jupyterlab.log``).
    """

    def __init__(self, jupyter: str | os.PathLike | None = None,
                 log_path: str | os.PathLike | None = None):
        self.jupyter = str(jupyter or Path(sys.executable).with_name("jupyter"))
        self.log_path = Path(log_path or OUT_DIR / "jupyterlab.log")
        self.tmp: Path | None = None
        self.proc: subprocess.Popen | None = None
        self.port = 0
        self.token = secrets.token_hex(24)

    # -- life cycle
    def start(self, timeout: float = 90.0) -> "LabServer":
        self.tmp = Path(tempfile.mkdtemp(prefix="handson-lab-browser-"))
        self.root = self.tmp / "root"
        self.root.mkdir()
        # The notebooks read ../data/...: give the copies the repository's layout.
        os.symlink(REPO / "data", self.root / "data")
        config_dir = self.tmp / "config"
        (config_dir / "labconfig").mkdir(parents=True)
        # Test-only setting: every cell in the DOM (JupyterLab's default windowing leaves cells
        # out of view unrendered, which the checks could not see).
        (config_dir / "labconfig" / "default_setting_overrides.json").write_text(json.dumps(
            {"@jupyterlab/notebook-extension:tracker": {"windowingMode": "none"}}))
        env = {k: v for k, v in os.environ.items() if not k.startswith(("JUPYTER", "JPY_"))}
        env.pop("HANDSON_LAB_HEADLESS", None)  # a person is at this screen: sliders must move
        env.setdefault("OPENBLAS_NUM_THREADS", "1")  # as tools/lab.py: `make lab`'s kernels
        env.update(
            MPLBACKEND="module://matplotlib_inline.backend_inline",  # as `make lab` sets it
            JUPYTER_CONFIG_DIR=str(config_dir),
            JUPYTER_CONFIG_PATH=str(JUPYTER_CONFIG),
            JUPYTER_DATA_DIR=str(self.tmp / "data"),
            JUPYTER_RUNTIME_DIR=str(self.tmp / "runtime"),
            IPYTHONDIR=str(self.tmp / "ipython"),
            PYTHONDONTWRITEBYTECODE="1",
        )
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        for attempt in range(3):  # a free port can be taken between the probe and the bind
            self.port = _free_port()
            log = open(self.log_path, "w")
            cmd = [self.jupyter, "lab", "--no-browser", f"--port={self.port}", "--port-retries=0",
                   "--ServerApp.ip=127.0.0.1", f"--IdentityProvider.token={self.token}",
                   f"--ServerApp.root_dir={self.root}"]
            if os.geteuid() == 0:
                cmd.append("--allow-root")
            self.proc = subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT,
                                         stdin=subprocess.DEVNULL, start_new_session=True)
            log.close()
            _LIVE_SERVERS.append(self)
            if signal.getsignal(signal.SIGTERM) in (signal.SIG_DFL, None):
                signal.signal(signal.SIGTERM, _on_sigterm)
            if self._wait_ready(timeout):
                return self
            self.stop()
        raise HarnessError(f"JupyterLab did not start; see {self.log_path}:\n"
                           + self.log_path.read_text()[-3000:])

    def _wait_ready(self, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                return False
            try:
                self.api("GET", "/api/status")
                return True
            except (OSError, urllib.error.URLError):
                time.sleep(0.2)
        return False

    def kernel_pids(self) -> list[int]:
        """PIDs of the kernels this server started (their connection files are in our tmp)."""
        if self.tmp is None:
            return []
        marker = str(self.tmp / "runtime").encode()
        pids = []
        for d in Path("/proc").iterdir():
            if d.name.isdigit():
                try:
                    if marker in (d / "cmdline").read_bytes():
                        pids.append(int(d.name))
                except OSError:
                    pass
        return pids

    def stop(self) -> None:
        """Shut the server down by its PID, then any kernel of it still alive by its PID."""
        proc, self.proc = self.proc, None
        if self in _LIVE_SERVERS:
            _LIVE_SERVERS.remove(self)
        if proc is not None and proc.poll() is None:
            proc.send_signal(signal.SIGTERM)  # Jupyter shuts its kernels down on SIGTERM
            try:
                proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=5)
        if proc is not None:
            try:  # anything left in the server's own process group
                os.killpg(proc.pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass
        for pid in self.kernel_pids():
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        if self.tmp is not None:
            shutil.rmtree(self.tmp, ignore_errors=True)
            self.tmp = None

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()

    # -- use
    @property
    def base_url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def api(self, method: str, path: str):
        req = urllib.request.Request(self.base_url + path, method=method,
                                     headers={"Authorization": f"token {self.token}"})
        with urllib.request.urlopen(req, timeout=10) as r:
            body = r.read()
        return json.loads(body) if body else None

    def stage(self, notebook: str | os.PathLike) -> str:
        """Copy a notebook into the server's root; return its path there (URL form).

        A notebook of this repository keeps its place (``notebooks/01_....ipynb``, so that
        ``../data`` resolves); any other goes under ``external/``.
        """
        src = Path(notebook).resolve()
        try:
            rel = src.relative_to(REPO)
        except ValueError:
            rel = Path("external") / src.name
        dst = self.root / rel
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(src, dst)
        return rel.as_posix()

    def lab_url(self, rel: str) -> str:
        # A workspace of its own per page, reset: no tab of an earlier notebook comes back.
        ws = "t" + secrets.token_hex(4)
        return f"{self.base_url}/lab/workspaces/{ws}/tree/{rel}?reset&token={self.token}"

    def shutdown_kernels(self) -> None:
        for k in self.api("GET", "/api/kernels") or []:
            try:
                self.api("DELETE", f"/api/kernels/{k['id']}")
            except urllib.error.URLError:
                pass


# ----------------------------------------------------------------------------- the browser

class Browser:
    """Headless Chromium (Debian's) through Playwright, with a fresh profile."""

    def __init__(self, executable: str | None = None):
        self.executable = executable or chromium_path()
        self._pw = self.context = None
        self._profile = None

    def start(self) -> "Browser":
        try:
            from playwright.sync_api import sync_playwright
        except ImportError as exc:
            raise HarnessError("Playwright is missing: `make test-browser` installs it "
                               "from the lock") from exc
        self._profile = tempfile.mkdtemp(prefix="handson-lab-chromium-")
        self._pw = sync_playwright().start()
        # Playwright refuses --user-data-dir in args: a persistent context *is* that profile.
        self.context = self._pw.chromium.launch_persistent_context(
            self._profile, executable_path=self.executable, headless=True, args=CHROMIUM_ARGS,
            viewport=VIEWPORT)
        return self

    def stop(self) -> None:
        try:
            if self.context is not None:
                self.context.close()
        finally:
            self.context = None
            if self._pw is not None:
                self._pw.stop()
                self._pw = None
            if self._profile:
                shutil.rmtree(self._profile, ignore_errors=True)

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()


# ----------------------------------------------------------------------------- the page

# Everything the checks read off the page, in one pass.
_READ_PAGE_JS = r"""
() => {
  const text = el => (el ? el.innerText : '');
  const headingText = h => {
    const c = h.cloneNode(true);
    c.querySelectorAll('.jp-InternalAnchorLink').forEach(a => a.remove());
    return c.textContent.trim();
  };
  const prose = root => {  // text outside code, math and preformatted blocks
    let s = '';
    const walk = n => {
      if (n.nodeType === 3) { s += n.textContent; return; }
      if (n.nodeType !== 1) return;
      const tag = n.tagName.toLowerCase();
      if (['code', 'pre', 'script', 'style', 'mjx-container', 'kbd', 'samp',
           'h1', 'h2', 'h3', 'h4', 'h5', 'h6'].includes(tag)) return;  // headings: checked apart
      if (n.classList.contains('MathJax') || n.classList.contains('jp-InternalAnchorLink')) return;
      n.childNodes.forEach(walk);
      if (['p', 'li', 'div', 'br', 'td', 'th'].includes(tag)) s += '\n';
    };
    walk(root);
    return s;
  };
  const cells = [...document.querySelectorAll('.jp-Notebook .jp-Cell')];
  return cells.map((cell, index) => {
    const type = cell.classList.contains('jp-CodeCell') ? 'code'
               : cell.classList.contains('jp-MarkdownCell') ? 'markdown' : 'raw';
    const editor = cell.querySelector('.jp-InputArea-editor .cm-content');
    const source = editor ? [...editor.querySelectorAll('.cm-line')].map(l => l.textContent).join('\n') : '';
    const prompt = text(cell.querySelector('.jp-InputArea-prompt')).trim();
    const outputs = [...cell.querySelectorAll('.jp-OutputArea-output')].map(o => {
      const mime = o.dataset.mimeType || (o.querySelector('[data-mime-type]') || {}).dataset?.mimeType || '';
      return {mime, text: text(o).slice(0, 2000),
              widget: !!o.querySelector('.jupyter-widgets'),
              sliders: o.querySelectorAll('.widget-slider').length,
              images: o.querySelectorAll('img').length};
    });
    const md = [...cell.querySelectorAll('.jp-RenderedMarkdown')];
    return {
      index, type, source: source.slice(0, 4000), prompt,
      rendered: type !== 'markdown' || cell.classList.contains('jp-mod-rendered'),
      outputs,
      headings: md.flatMap(r => [...r.querySelectorAll('h1,h2,h3,h4,h5,h6')])
                  .map(h => ({level: +h.tagName[1], text: headingText(h)})),
      prose: md.map(prose).join('\n').slice(0, 20000),
      mathErrors: [...cell.querySelectorAll('mjx-merror, .MathJax_Error')]
                    .map(e => (e.getAttribute('data-mjx-error') || e.textContent).slice(0, 200)),
    };
  });
}
"""

_TOASTS_JS = r"""
() => [...document.querySelectorAll('.Toastify__toast, .jp-toast-message')]
        .map(t => t.innerText.trim()).filter(Boolean)
"""

# Pixels on an image's outermost rows and columns that differ from its corner colour.
_BORDER_JS = r"""
async (img) => {
  if (!img.complete) await new Promise(r => { img.onload = img.onerror = r; });
  const w = img.naturalWidth, h = img.naturalHeight;
  if (!w || !h) return {broken: true};
  const c = document.createElement('canvas'); c.width = w; c.height = h;
  const g = c.getContext('2d'); g.drawImage(img, 0, 0);
  const d = g.getImageData(0, 0, w, h).data;
  const px = (x, y) => { const i = 4 * (y * w + x); return [d[i], d[i+1], d[i+2], d[i+3]]; };
  const bg = px(0, 0);
  const off = p => Math.abs(p[0]-bg[0]) + Math.abs(p[1]-bg[1]) + Math.abs(p[2]-bg[2]) + Math.abs(p[3]-bg[3]) > 60;
  const count = (pts) => pts.filter(([x, y]) => off(px(x, y))).length;
  const xs = [...Array(w).keys()], ys = [...Array(h).keys()];
  return {w, h, bg,
          top: count(xs.map(x => [x, 0])), bottom: count(xs.map(x => [x, h - 1])),
          left: count(ys.map(y => [0, y])), right: count(ys.map(y => [w - 1, y]))};
}
"""

# Content digests of a panel's images (the bytes, not the blob URL: a redraw that produces the
# same picture is no change).
_DIGESTS_JS = r"""
async (panel) => {
  const out = [];
  for (const img of panel.querySelectorAll('img')) {
    if (!img.src) { out.push(''); continue; }
    try {
      const buf = await (await fetch(img.src)).arrayBuffer();
      const h = await crypto.subtle.digest('SHA-256', buf);
      out.push([...new Uint8Array(h)].map(b => b.toString(16).padStart(2, '0')).join(''));
    } catch (e) { out.push('unreadable:' + img.src); }
  }
  return out;
}
"""

# Arms a one-shot timer: key press (capture phase) -> every image of the panel replaced and
# decoded, the next frame about to be painted.
_ARM_LATENCY_JS = r"""
(panel) => {
  const imgs = [...panel.querySelectorAll('img')];
  const before = imgs.map(i => i.src);
  const st = {t0: null, tsrc: null, t1: null, done: false};
  window.__handsonLatency = st;
  document.addEventListener('keydown', () => { if (st.t0 === null) st.t0 = performance.now(); },
                            {capture: true, once: true});
  const check = () => {
    if (st.done) return;
    if (imgs.every((img, k) => img.src !== before[k] && img.complete && img.naturalWidth)) {
      st.done = true;
      requestAnimationFrame(() => { st.t1 = performance.now(); });
      obs.disconnect();
    }
  };
  const obs = new MutationObserver(muts => {
    for (const m of muts) if (m.target.tagName === 'IMG') {
      if (st.tsrc === null) st.tsrc = performance.now();  // the new image's bytes are here
      m.target.addEventListener('load', check, {once: true});
    }
    check();
  });
  obs.observe(panel, {attributes: true, subtree: true, attributeFilter: ['src']});
}
"""


@dataclass
class Problem:
    check: str   # one of CHECKS
    where: str   # "cell 12 (panel = gain_panel(...)" or "page"
    what: str

    def __str__(self):
        return f"[{self.check}] {self.where}: {self.what}"


@dataclass
class SliderInfo:
    label: str
    presses_to_cross: float | None = None


@dataclass
class PanelInfo:
    cell: int
    sliders: list[SliderInfo] = field(default_factory=list)
    screenshot: str = ""


@dataclass
class NotebookReport:
    notebook: str
    problems: list[Problem] = field(default_factory=list)
    panels: list[PanelInfo] = field(default_factory=list)
    screenshots: list[str] = field(default_factory=list)
    timings: dict[str, float] = field(default_factory=dict)

    def by_check(self, check: str) -> list[Problem]:
        return [p for p in self.problems if p.check == check]

    def summary(self, check: str | None = None) -> str:
        probs = self.problems if check is None else self.by_check(check)
        return "\n".join(str(p) for p in probs)


def _where(cell: dict) -> str:
    first = next((ln.strip() for ln in cell["source"].splitlines() if ln.strip()), "")
    if len(first) > 60:
        first = first[:57] + "..."
    return f"cell {cell['index']} ({cell['type']}: {first!r})"


class NotebookSession:
    """One notebook open in JupyterLab, in its own browser tab."""

    def __init__(self, lab: LabServer, browser: Browser, notebook: str | os.PathLike):
        self.lab, self.browser = lab, browser
        self.notebook = Path(notebook)
        self.page = None
        self.console_errors: list[str] = []
        self.last_split: tuple[float, float] | None = None

    # -- opening and running
    def open(self, timeout: float = 90.0) -> None:
        rel = self.lab.stage(self.notebook)
        self.page = self.browser.context.new_page()
        self.page.on("console", lambda m: self.console_errors.append(m.text)
                     if m.type == "error" else None)
        self.page.goto(self.lab.lab_url(rel), timeout=timeout * 1e3)
        self.page.wait_for_selector(".jp-NotebookPanel .jp-Notebook .jp-Cell",
                                    timeout=timeout * 1e3)
        # The kernel is ready once the status bar says so ("Python 3 (ipykernel) | Idle"); the
        # toolbar's indicator says "idle" before the kernel has even started.
        self.page.wait_for_function(
            """() => [...document.querySelectorAll('.jp-StatusBar-TextItem')]
                      .some(e => /\\| Idle$/.test(e.innerText.trim()) && !/No Kernel/.test(e.innerText))""",
            timeout=timeout * 1e3, polling=100)
        self.wait_idle(timeout)

    def close(self) -> None:
        """Close the tab and shut its kernel down (quietly: the server may be gone already)."""
        try:
            if self.page is not None:
                self.page.close()
        except Exception:
            pass
        self.page = None
        try:
            self.lab.shutdown_kernels()
        except (OSError, urllib.error.URLError):
            pass

    def wait_idle(self, timeout: float = RUN_TIMEOUT_S) -> None:
        """Wait until the kernel is idle and no cell is queued or running, for half a second."""
        self.page.wait_for_function(
            """() => {
                 const ind = document.querySelector('.jp-NotebookPanel .jp-Notebook-ExecutionIndicator');
                 const idle = ind && ind.dataset.status === 'idle';
                 const busy = [...document.querySelectorAll('.jp-Notebook .jp-InputArea-prompt')]
                                .some(p => p.textContent.includes('*'));
                 const now = performance.now();
                 if (!idle || busy) { window.__handsonIdleSince = null; return false; }
                 if (window.__handsonIdleSince == null) window.__handsonIdleSince = now;
                 return now - window.__handsonIdleSince > 500;
               }""", timeout=timeout * 1e3, polling=100)

    def unfold_headings(self) -> int:
        """Unfold every section the notebook opens folded (its Appendix), as a student does: a
        click on the "cells hidden" button under the heading, or on the heading's caret.
        Returns how many sections were folded."""
        unfolded = 0
        for _ in range(50):  # a folded section inside another shows up once its parent opens
            shown = self.page.locator(".jp-Notebook .jp-showHiddenCellsButton:visible")
            if shown.count():
                shown.first.click()
            else:
                caret = self.page.locator(".jp-Notebook .jp-collapseHeadingButton.jp-mod-collapsed")
                if not caret.count():
                    return unfolded
                cell = caret.first.locator("xpath=ancestor::div[contains(@class, 'jp-Cell')][1]")
                cell.hover()
                caret.first.click()
            unfolded += 1
        raise HarnessError("headings kept folding: more than 50 folded sections")

    def run_menu(self, command: str) -> None:
        """Click Run in the menu bar, then the item of ``command`` (as a student would)."""
        self.page.click("li.lm-MenuBar-item:has-text('Run')")
        self.page.click(f"li.lm-Menu-item[data-command='{command}']")

    def run_all(self) -> float:
        t0 = time.monotonic()
        self.run_menu("runmenu:run-all")
        self.wait_started()
        self.wait_idle()
        self.wait_widgets()
        return time.monotonic() - t0

    def wait_started(self, timeout: float = 30.0) -> None:
        """Wait until some code cell is queued, running or done (its prompt not '[ ]:')."""
        self.page.wait_for_function(
            """() => [...document.querySelectorAll('.jp-Notebook .jp-CodeCell .jp-InputArea-prompt')]
                      .some(p => /\\[(\\*|\\d+)\\]/.test(p.textContent))""",
            timeout=timeout * 1e3, polling=50)

    def wait_widgets(self, timeout: float = 30.0) -> None:
        """Give widget views time to leave 'Loading widget...' (what stays is reported)."""
        try:
            self.page.wait_for_function(
                """() => ![...document.querySelectorAll('.jp-OutputArea-output')]
                          .some(o => o.innerText.includes('Loading widget'))""",
                timeout=timeout * 1e3, polling=200)
        except Exception:
            pass

    def cells(self) -> list[dict]:
        return self.page.evaluate(_READ_PAGE_JS)

    def prompts(self) -> list[str]:
        return self.page.evaluate("""() => [...document.querySelectorAll('.jp-Notebook .jp-Cell')]
            .map(c => (c.querySelector('.jp-InputArea-prompt') || {}).textContent || '')""")

    def cell(self, index: int):
        return self.page.locator(".jp-Notebook .jp-Cell").nth(index)

    def panels(self) -> list[int]:
        """Indices of the cells whose output is a rendered gain panel (sliders + images)."""
        return [c["index"] for c in self.cells()
                if any(o["sliders"] and o["images"] for o in c["outputs"])]

    def screenshot(self, path: Path, locator=None) -> str:
        path.parent.mkdir(parents=True, exist_ok=True)
        (locator or self.page).screenshot(path=str(path))
        return str(path)

    def scroll_top(self) -> None:
        self.page.evaluate("""() => { for (const el of document.querySelectorAll(
            '.jp-NotebookPanel .jp-WindowedPanel-outer, .jp-NotebookPanel .jp-Notebook'))
            el.scrollTop = 0; }""")

    # -- panels and sliders
    def panel_root(self, cell_index: int):
        return self.cell(cell_index).locator(".jp-OutputArea-output:has(.widget-slider)").first

    def digests(self, cell_index: int) -> list[str]:
        return self.panel_root(cell_index).evaluate_handle("el => el").evaluate(_DIGESTS_JS)

    def slider_labels(self, cell_index: int) -> list[str]:
        return self.panel_root(cell_index).locator(".widget-slider .widget-label").all_inner_texts()

    def _handle(self, cell_index: int, k: int):
        return self.panel_root(cell_index).locator(".widget-slider").nth(k).locator(".noUi-handle")

    def slider_state(self, cell_index: int, k: int) -> dict:
        """The slider's range and position as noUiSlider holds them (the exponent, for a log
        slider). Its aria-value* attributes are rounded to one decimal: useless here."""
        return (self.panel_root(cell_index).locator(".widget-slider").nth(k)
                .locator(".noUi-target").evaluate(
                    """t => { const a = t.noUiSlider, r = a.options.range;
                              return {min: +r.min, max: +r.max, now: +a.get(),
                                      step: +(a.options.step || 0)}; }"""))

    def readout(self, cell_index: int, k: int) -> str:
        return (self.panel_root(cell_index).locator(".widget-slider").nth(k)
                .locator(".widget-readout").inner_text())

    def wait_image_change(self, cell_index: int, before: list[str],
                          timeout: float = MOVE_TIMEOUT_S) -> list[str] | None:
        """The panel's new image digests once they differ from ``before``; None when none came
        within ``timeout`` s, or when the kernel has been idle for :data:`QUIET_S` without one
        (it has then answered the move: no new image is on its way)."""
        deadline = time.monotonic() + timeout
        idle_since = None
        while time.monotonic() < deadline:
            now = self.digests(cell_index)
            if now != before and all(now):
                return now
            if self.kernel_idle():
                idle_since = idle_since or time.monotonic()
                if time.monotonic() - idle_since > QUIET_S:
                    return None
            else:
                idle_since = None
            time.sleep(0.05)
        return None

    def kernel_idle(self) -> bool:
        """The status bar says the kernel is idle (it reports busy for widget messages too)."""
        return self.page.evaluate("""() => [...document.querySelectorAll('.jp-StatusBar-TextItem')]
            .some(e => /\\| Idle$/.test(e.innerText.trim()))""")

    def settle(self, cell_index: int, quiet: float = 0.4, timeout: float = MOVE_TIMEOUT_S):
        """Wait until the kernel is idle and the panel's images stop changing for ``quiet`` s
        (a drag sends several values; the last image is the one to look at)."""
        self.wait_idle(timeout)
        deadline = time.monotonic() + timeout
        last, since = self.digests(cell_index), time.monotonic()
        while time.monotonic() < deadline:
            time.sleep(0.1)
            now = self.digests(cell_index)
            if now != last:
                last, since = now, time.monotonic()
            elif time.monotonic() - since >= quiet:
                break
        return last

    def press(self, cell_index: int, k: int, key: str) -> None:
        self._handle(cell_index, k).focus()
        self.page.keyboard.press(key)

    def key_direction(self, cell_index: int, k: int) -> str:
        s = self.slider_state(cell_index, k)
        return "ArrowLeft" if s["now"] >= s["max"] - 1e-12 else "ArrowRight"

    def drag(self, cell_index: int, k: int, dx: float | None = None) -> None:
        """Drag slider ``k``'s handle a sixth of its track (towards the far end), or one notch
        and a fifth where its notches lie further apart (a slider of four values)."""
        slider = self.panel_root(cell_index).locator(".widget-slider").nth(k)
        slider.scroll_into_view_if_needed()
        track = slider.locator(".noUi-base").bounding_box()
        hb = self._handle(cell_index, k).bounding_box()
        x, y = hb["x"] + hb["width"] / 2, hb["y"] + hb["height"] / 2
        if dx is None:
            s = self.slider_state(cell_index, k)
            notch = track["width"] * s["step"] / (s["max"] - s["min"]) if s["step"] else 0.0
            dx = max(track["width"] / 6, 1.2 * notch) * (
                1 if x < track["x"] + track["width"] / 2 else -1)
        self.page.mouse.move(x, y)
        self.page.mouse.down()
        self.page.mouse.move(x + dx, y, steps=4)
        self.page.mouse.up()

    def checkbox_labels(self, cell_index: int) -> list[str]:
        return self.panel_root(cell_index).locator(".widget-checkbox").all_inner_texts()

    def _checkbox(self, cell_index: int, k: int):
        return self.panel_root(cell_index).locator(".widget-checkbox input").nth(k)

    def timed_press(self, cell_index: int, k: int, key: str,
                    timeout: float = MOVE_TIMEOUT_S, checkbox: bool = False) -> float | None:
        """Milliseconds from the key press on slider ``k`` (or checkbox ``k``: press " ") to
        the panel's new image in the page; None if none.

        ``self.last_split`` keeps the part until the new image's bytes reached the page (kernel
        round trip: the message, the redraw, the PNG back) and the rest (decode and paint)."""
        panel = self.panel_root(cell_index).element_handle()
        (self._checkbox if checkbox else self._handle)(cell_index, k).focus()
        self.page.evaluate(_ARM_LATENCY_JS, panel)
        self.page.keyboard.press(key)
        try:
            self.page.wait_for_function("() => window.__handsonLatency.t1 !== null",
                                        timeout=timeout * 1e3, polling="raf")
        except Exception:
            return None
        st = self.page.evaluate("() => window.__handsonLatency")
        self.last_split = (st["tsrc"] - st["t0"], st["t1"] - st["tsrc"])
        return st["t1"] - st["t0"]

    def run_cells(self, first: int, last: int) -> None:
        """Select cells ``first..last`` (click, shift-click on their prompts) and run them with
        Ctrl+Enter (Shift+Enter would add a cell after the notebook's last)."""
        self.page.keyboard.press("Escape")
        self.cell(first).locator(".jp-InputPrompt").first.click()
        if last > first:
            self.cell(last).locator(".jp-InputPrompt").first.click(modifiers=["Shift"])
        before = self.prompts()
        self.page.keyboard.press("Control+Enter")
        self.page.wait_for_function(
            """([before, first, last]) => {
                 const p = [...document.querySelectorAll('.jp-Notebook .jp-Cell')]
                             .map(c => (c.querySelector('.jp-InputArea-prompt') || {}).textContent || '');
                 for (let i = first; i <= last; i++) if (p[i] !== before[i]) return true;
                 return false;
               }""", arg=[before, first, last], timeout=30e3, polling=50)
        self.wait_idle()
        self.wait_widgets()


# ----------------------------------------------------------------------------- the checks

def check_outputs(cells: list[dict], check: str, indices=None) -> list[Problem]:
    """Errors and stderr shown, and code cells that did not run (prompt not '[n]:')."""
    probs, skipped, errored = [], [], False
    for c in cells:
        if c["type"] != "code" or (indices is not None and c["index"] not in indices):
            continue
        if not c["source"].strip():
            continue
        if not re.fullmatch(r"\[\d+\]:", c["prompt"]):
            if errored:  # Run stops at an error: one line for what it left
                skipped.append(c["index"])
            else:
                probs.append(Problem(check, _where(c), f"did not run (prompt {c['prompt']!r})"))
        for o in c["outputs"]:
            if o["mime"] == "application/vnd.jupyter.stderr":
                is_error = bool(re.search(r"(Error|Exception|Traceback)", o["text"]))
                errored |= is_error
                kind = "an error" if is_error else "stderr output"
                probs.append(Problem(check, _where(c), f"shows {kind}: "
                                     + o["text"].strip()[-600:]))
    if skipped:
        where = (f"cell {skipped[0]}" if len(skipped) == 1 else
                 f"cells {skipped[0]}-{skipped[-1]}")
        probs.append(Problem(check, where, f"{len(skipped)} code cell"
                             f"{'s' if len(skipped) > 1 else ''} did not run: execution stopped "
                             "at the error above"))
    return probs


def _check_markdown(cells: list[dict]) -> list[Problem]:
    probs = []
    h1 = [(c, h) for c in cells for h in c["headings"] if h["level"] == 1]
    if len(h1) != 1:
        listed = "; ".join(f"{h['text'][:50]!r} in cell {c['index']}" for c, h in h1[:8])
        probs.append(Problem("markdown", "notebook",
                             f"{len(h1)} H1 headings, expected exactly one (the title)"
                             + (f": {listed}" + (" ..." if len(h1) > 8 else "") if h1 else "")))
    for c in cells:
        if not c["rendered"]:
            probs.append(Problem("markdown", _where(c), "Markdown cell not rendered"))
        for h in c["headings"]:
            bad = [s for s in ("#", "**", "`") if s in h["text"]]
            if bad:
                probs.append(Problem("markdown", _where(c), f"heading H{h['level']} "
                                     f"{h['text'][:80]!r} shows literal {' '.join(bad)}"))
        for line in c["prose"].splitlines():
            bad = [s for s in ("**", "`") if s in line]
            if bad:
                probs.append(Problem("markdown", _where(c), f"prose shows literal "
                                     f"{' '.join(bad)}: {line.strip()[:100]!r}"))
        for e in c["mathErrors"]:
            probs.append(Problem("markdown", _where(c), f"math not typeset: {e!r}"))
    return probs


def _check_widgets(cells: list[dict]) -> list[Problem]:
    probs = []
    for c in cells:
        for o in c["outputs"]:
            t = o["text"]
            if "Loading widget" in t:
                probs.append(Problem("widgets", _where(c), "still shows 'Loading widget...'"))
            if "Error displaying widget" in t or "Error rendering" in t:
                probs.append(Problem("widgets", _where(c), "shows " + t.strip()[:200]))
            if not o["widget"] and _WIDGET_REPR.match(t):
                probs.append(Problem("widgets", _where(c), "shows a widget's text repr instead "
                                     f"of the widget: {t.strip()[:120]!r}"))
            if "Gain panel at its default state" in t:
                probs.append(Problem("widgets", _where(c), "shows the headless stand-in of a "
                                     "panel (HANDSON_LAB_HEADLESS set in the kernel?)"))
            if o["widget"] and o["sliders"] and "failed" in t:
                probs.append(Problem("widgets", _where(c), "panel says: " + t.strip()[-300:]))
            if o["widget"] and o["sliders"] and not o["images"]:
                probs.append(Problem("widgets", _where(c), "panel has sliders but no image"))
    return probs


def _check_figures(session: NotebookSession, cells: list[dict],
                   indices=None) -> list[Problem]:
    probs = []
    for c in cells:
        if indices is not None and c["index"] not in indices:
            continue
        if not any(o["images"] for o in c["outputs"]):
            continue
        imgs = session.cell(c["index"]).locator(".jp-OutputArea-output img")
        for k in range(imgs.count()):
            r = imgs.nth(k).evaluate(_BORDER_JS)
            if r.get("broken"):
                probs.append(Problem("figures", _where(c), f"image {k + 1} does not load"))
                continue
            edges = [f"{side} ({r[side]} px)" for side in ("left", "right", "top", "bottom")
                     if r[side]]
            if edges:
                probs.append(Problem("figures", _where(c), f"image {k + 1} ({r['w']}x{r['h']}) "
                                     "has drawing on its edge, cut off: " + ", ".join(edges)))
    return probs


def _move_slider(session, cell_index, k, label, where, probs, moved_how, changed_how, act):
    """Move slider ``k`` with ``act()``; a problem if it did not move or the image did not
    change. Returns the slider's states before and after, or None after a problem."""
    before, state0 = session.digests(cell_index), session.slider_state(cell_index, k)
    act()
    after = session.wait_image_change(cell_index, before)
    session.settle(cell_index)
    state1 = session.slider_state(cell_index, k)
    if state1["now"] == state0["now"]:
        probs.append(Problem("sliders", where, f"slider {label!r} did not move {moved_how}"))
    elif after is None:
        probs.append(Problem("sliders", where, f"slider {label!r}: the image did not change "
                             f"{changed_how} (value {state0['now']:.4g} -> {state1['now']:.4g})"))
    else:
        return state0, state1
    return None


def _check_panel(session: NotebookSession, cell_index: int, cells: list[dict],
                 out: Path, stem: str, n: int) -> tuple[PanelInfo, list[Problem]]:
    """Move every slider by keyboard and by drag; each move must change the image."""
    cell = cells[cell_index]
    where = _where(cell)
    info = PanelInfo(cell=cell_index)
    probs: list[Problem] = []
    root = session.panel_root(cell_index)
    root.scroll_into_view_if_needed()
    info.screenshot = session.screenshot(out / f"{stem}-panel{n}.png", root)
    for k, label in enumerate(session.slider_labels(cell_index)):
        s = SliderInfo(label=label)
        info.sliders.append(s)
        # Keyboard: one arrow press.
        moved = _move_slider(session, cell_index, k, label, where, probs, "on an arrow key press",
                             "after a key press",
                             lambda: session.press(cell_index, k,
                                                   session.key_direction(cell_index, k)))
        if moved is not None:
            state0, state1 = moved
            step = abs(state1["now"] - state0["now"])
            s.presses_to_cross = (state1["max"] - state1["min"]) / step
            if s.presses_to_cross > MAX_KEY_PRESSES + 1e-9:
                probs.append(Problem("sliders", where, f"slider {label!r} needs "
                                     f"{s.presses_to_cross:.0f} arrow presses to cross its "
                                     f"range (at most {MAX_KEY_PRESSES})"))
        # Mouse: a drag of the handle.
        _move_slider(session, cell_index, k, label, where, probs, "when its handle was dragged",
                     "after a drag", lambda: session.drag(cell_index, k))
    session.screenshot(out / f"{stem}-panel{n}-moved.png", root)
    return info, probs


def check_notebook(lab: LabServer, browser: Browser, notebook: str | os.PathLike,
                   out_dir: str | os.PathLike = OUT_DIR) -> NotebookReport:
    """Open, run and check one notebook in the browser. See :data:`CHECKS`."""
    nb = Path(notebook)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    report = NotebookReport(notebook=str(nb))
    committed = nb.read_bytes()
    session = NotebookSession(lab, browser, nb)
    t0 = time.monotonic()
    try:
        session.open()
        report.timings["open"] = time.monotonic() - t0
        # The Appendix opens folded; every check below reads every cell, so unfold it first.
        session.unfold_headings()
        toasts = session.page.evaluate(_TOASTS_JS)
        report.timings["run all"] = session.run_all()
        toasts += session.page.evaluate(_TOASTS_JS)
        for t in dict.fromkeys(toasts):
            report.problems.append(Problem("page", "page", f"notification over the notebook: "
                                           f"{t[:120]!r}"))
        cells = session.cells()
        session.scroll_top()
        report.screenshots.append(session.screenshot(out / f"{nb.stem}.png"))
        report.problems += check_outputs(cells, "runs")
        for c in cells:
            if c["type"] == "code" and any(o["mime"] == "application/vnd.jupyter.stderr"
                                           for o in c["outputs"]):
                loc = session.cell(c["index"])
                loc.scroll_into_view_if_needed()
                report.screenshots.append(session.screenshot(
                    out / f"{nb.stem}-cell{c['index']}-error.png", loc))
        report.problems += _check_markdown(cells)
        report.problems += _check_widgets(cells)
        report.problems += _check_figures(session, cells)
        t1 = time.monotonic()
        panels = session.panels()
        for n, p in enumerate(panels, 1):
            info, probs = _check_panel(session, p, cells, out, nb.stem, n)
            report.panels.append(info)
            report.problems += probs
            # The panel's moved state must not break what follows: re-run up to the next panel.
            nxt = next((q for q in panels if q > p), len(cells))
            if nxt - 1 > p:
                before = session.prompts()
                session.run_cells(p + 1, nxt - 1)
                after = session.cells()
                probs = check_outputs(after, "after-panels", indices=range(p + 1, nxt))
                if not any("error" in q.what for q in probs):
                    probs += [Problem("after-panels", _where(c), "was not run again (its "
                                      f"prompt still says {c['prompt']!r})")
                              for c in after[p + 1:nxt] if c["type"] == "code"
                              and c["source"].strip() and c["prompt"] == before[c["index"]]]
                report.problems += probs
                report.problems += _check_figures(session, after, indices=range(p + 1, nxt))
        for info in report.panels:  # the moved panels' images must not be cut either
            for prob in _check_figures(session, session.cells(), indices=[info.cell]):
                if prob not in report.problems:
                    report.problems.append(prob)
        report.timings["panels"] = time.monotonic() - t1
    except Exception as exc:
        if session.page is not None:
            try:
                report.screenshots.append(session.screenshot(out / f"{nb.stem}-harness-error.png"))
            except Exception:
                pass
        raise HarnessError(f"{nb.name}: the harness failed: {exc}") from exc
    finally:
        session.close()
        if nb.read_bytes() != committed:
            report.problems.append(Problem("page", "notebook file",
                                           "the notebook on disk changed during the run"))
        report.timings["total"] = time.monotonic() - t0
    (out / f"{nb.stem}.json").write_text(json.dumps(
        {"notebook": report.notebook, "timings": report.timings,
         "problems": [p.__dict__ for p in report.problems],
         "panels": [{"cell": i.cell, "screenshot": i.screenshot,
                     "sliders": [s.__dict__ for s in i.sliders]} for i in report.panels],
         "screenshots": report.screenshots}, indent=1))
    return report


def notebooks_to_test() -> list[Path]:
    """The notebooks under test: ``$HANDSON_BROWSER_NOTEBOOKS`` (files or folders, separated
    by ``os.pathsep``) or every ``notebooks/*.ipynb``."""
    spec = os.environ.get("HANDSON_BROWSER_NOTEBOOKS", "")
    paths = [Path(p) for p in spec.split(os.pathsep) if p] or [REPO / "notebooks"]
    found: list[Path] = []
    for p in paths:
        p = p if p.is_absolute() else (Path.cwd() / p)
        found += sorted(p.glob("*.ipynb")) if p.is_dir() else [p]
    return found
