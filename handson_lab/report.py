"""The report a student hands in, made from the notebook they solved.

``handson-lab report NOTEBOOK`` (:mod:`handson_lab.cli`) turns a solved or partly solved
notebook into the module's report, as HTML or as PDF (nbconvert's ``webpdf`` exporter on a
Chromium; no LaTeX). What goes in is read off the markup the notebooks already carry, never
guessed from the text:

* **The sections.** A Markdown cell with a ``## `` heading opens a section. The
  report keeps the sections whose heading names an exercise as the handout numbers them
  (``## Pre-lab 3 — ...``, ``## Lab 1 (cont.) — ...``) and those holding a cell of the student's
  work (nbgrader metadata with a grade id, :mod:`handson_lab.markup`), in the notebook's order,
  which is the handout's. The introduction, the run-this-cell preamble, the set-up of the lab
  and the appendices stay in the notebook.
* **Code.** The student's code (cells with nbgrader solution metadata) is shown, without its
  ``record(...)`` statements and without the edition's "Needs the results of ..." comments;
  every other cell shows its outputs only. The placeholder cell of the student edition
  (``"handson_lab": {"placeholders": true}``), the cells that only record and what ``record``
  displays (output metadata ``"handson_lab": {"record": key}``) are left out.
* **Unanswered work.** A stub still in a cell (:data:`handson_lab.student.CODE_STUB`) and an
  answer cell still reading :data:`handson_lab.student.TEXT_STUB` show as *not answered*, where
  the answer would be.
* **Outputs.** Figures, tables and printed text as the notebook saved them (or as
  :func:`execute` made them); a failed cell shows its error in one line, and a cell that
  stopped on an exercise not done yet (:class:`handson_lab.student.Unsolved`) says which;
  interactive panels' widget views and what went to stderr are left out.

The title block gives the course, the module, the student's name (``--name``, or the
notebook's ``metadata.authors``) and the date. The PDF is printed on A4 or US Letter
(``--paper``; by default the paper of the user's locale, :func:`default_paper`).
``--with-feedback`` appends the feedback file that ``handson-lab grade`` writes
(:mod:`handson_lab.grading`).

See Also
--------
handson_lab.student : the student edition and its markup.
handson_lab.grading : grading the same notebook.
"""

from __future__ import annotations

import ast
import copy
import datetime as _dt
import html
import os
import re
import shutil
import subprocess
import time
from pathlib import Path

from ._args import check_notebooks, fail, out_dir, refusal
from .markup import BEGIN, END, exercise_of, is_record_call, nbgrader_meta, parse_code
from .sandbox import Limits
from .student import CODE_STUB, TEXT_STUB

__all__ = ["COURSE", "EXERCISE_HEADING", "HIDE_INPUT", "PAPERS", "ReportError", "sections",
           "report_notebook", "execute", "chromium_path", "default_paper", "render", "figures",
           "today", "add_arguments", "report_command"]

#: The course, as the title block names it (a notebook's ``metadata.handson_lab.course``
#: overrides it).
COURSE = "ME 403 Introduction to Robotics · HandsOn-SEA laboratory modules"

#: The papers the PDF is printed on: ``--paper``'s names and Chromium's (Playwright's
#: ``page.pdf(format=...)``), with their sizes in mm, width by height, as glibc's locales give
#: them (``locale -k LC_PAPER``; ISO 216 for A4, ANSI/ASME Y14.1 for Letter).
PAPERS = {"a4": ("A4", (210, 297)), "letter": ("Letter", (216, 279))}

#: A section heading that names an exercise of the handout.
EXERCISE_HEADING = re.compile(r"^##\s+(Pre-lab|Lab)\s+\d+\b")

#: The cell tag the report sets (in its own copy) on cells whose code it hides; nbconvert's
#: TagRemovePreprocessor removes their input.
HIDE_INPUT = "handson-report-hide-input"

_STUB_LINE = re.compile(r"^\s*" + re.escape(CODE_STUB).replace(r"\{label\}", r"(?P<label>[^)]*)")
                        + r"\s*$")
#: What an error caused by a placeholder says of it: its message, its class's name or its repr
#: (handson_lab.student.Unsolved, unsolved).
_UNSOLVED = re.compile(r"(?P<name>[A-Za-z_]\w*)(?: is|,|:) not computed yet[:,] do "
                       r"(?P<exercise>.+?) first")
_NEEDS = "# Needs the results of "
_WIDGET = "application/vnd.jupyter.widget-view+json"
_IMAGES = ("image/png", "image/jpeg", "image/svg+xml")
#: matplotlib's animation player (``anim.to_jshtml()``): its frames embedded as data URLs (a
#: backslash and a newline break the base64 lines), the first shown until it plays.
_PLAYER = '<div class="animation">'
_FIRST_FRAME = re.compile(r'frames\[0\] = "data:image/(?P<fmt>png|jpeg);base64,'
                          r'(?P<data>[A-Za-z0-9+/=\\\s]+)"')
_FRAMES = re.compile(r"var frames = new Array\((?P<n>\d+)\)")
#: Where browsers usually are; ``HANDSON_BROWSER_CHROMIUM`` names another (as the browser
#: tests read it).
_CHROMIUMS = ("/usr/bin/chromium", "chromium", "chromium-browser", "google-chrome",
              "google-chrome-stable")
#: Debian's MathJax (libjs-mathjax), so that the PDF's mathematics renders without a network.
_LOCAL_MATHJAX = Path("/usr/share/javascript/mathjax/MathJax.js")

_CSS = """<style>
.handson-title { border-bottom: 2px solid #444; margin-bottom: 1.5em; padding-bottom: .5em; }
.handson-title p { margin: .2em 0; }
.handson-missing { border-left: 4px solid #c0392b; background: #fdecea; padding: .4em .8em;
  margin: .4em 0; font-weight: bold; }
.handson-error { border-left: 4px solid #c0392b; font-family: monospace; font-size: 90%;
  padding: .2em .8em; white-space: pre-wrap; }
.handson-stopped { border-left: 4px solid #999; color: #555; font-style: italic;
  padding: .2em .8em; }
.handson-caption { color: #555; font-size: 90%; font-style: italic; margin: .2em 0 .8em; }
img { max-width: 100%; break-inside: avoid; page-break-inside: avoid; }
.jp-InputArea pre, .jp-OutputArea pre { white-space: pre-wrap; overflow-wrap: anywhere; }
h2, h3 { break-after: avoid; page-break-after: avoid; }
</style>"""


class ReportError(ValueError):
    """The report cannot be made; the message says why, in one line."""


# --- what goes in ---------------------------------------------------------------------------

def _source(cell) -> str:
    src = cell.get("source", "")
    return "".join(src) if isinstance(src, list) else str(src)


def sections(nb) -> list[tuple[str, list[int]]]:
    """The report's sections of ``nb``: ``(heading line, cell indices)``, in order."""
    found: list[tuple[str, list[int]]] = []
    current: tuple[str, list[int]] | None = None
    for i, cell in enumerate(nb["cells"]):
        heads = [line for line in _source(cell).split("\n") if line.startswith("## ")]
        if cell["cell_type"] == "markdown" and heads:
            current = (heads[0], [])
            found.append(current)
        if current is not None:
            current[1].append(i)
    return [(h, cells) for h, cells in found
            if EXERCISE_HEADING.match(h) or any(nbgrader_meta(nb["cells"][i]).get("grade_id")
                                                 for i in cells)]


def _label(cell) -> str | None:
    try:
        return exercise_of(nbgrader_meta(cell).get("grade_id", ""))[1]
    except ValueError:
        return None


def _missing(label: str, what: str) -> dict:
    import nbformat

    text = f"{label[:1].upper() + label[1:]}: not answered ({what})"
    return nbformat.v4.new_markdown_cell(f'<div class="handson-missing">{html.escape(text)}'
                                         "</div>")


def _add(body: list, notice) -> None:
    """Append ``notice`` unless it says what the item before it says."""
    if not body or body[-1]["source"] != notice["source"]:
        body.append(notice)


def _records_only(node) -> bool:
    """Whether a statement only records: ``record(...)``, or a loop or block of such."""
    if isinstance(node, ast.Expr):
        return is_record_call(node.value)
    if isinstance(node, (ast.For, ast.While, ast.If, ast.With)):
        return all(map(_records_only, node.body + getattr(node, "orelse", [])))
    return False


def _shown_code(src: str) -> tuple[str, list[str]]:
    """The student's code as the report shows it, and the exercises whose stub is still in it.

    Removed: stubs (the marker line and its ``raise``), ``record(...)`` statements (and loops
    of them), the edition's comment naming the exercises a cell needs, and a solution's region
    markers.
    """
    src = "\n".join(line for line in src.split("\n") if line.strip() not in (BEGIN, END))
    lines = src.split("\n")
    drop: set[int] = set()
    stubs: list[str] = []
    tree = parse_code(src)

    def drop_records(stmts):
        for node in stmts:
            if _records_only(node):
                drop.update(range(node.lineno - 1, node.end_lineno))
            else:
                for field in ("body", "orelse", "finalbody", "handlers"):
                    drop_records(getattr(node, field, None) or [])

    drop_records(tree.body if tree is not None else [])
    for node in ast.walk(tree) if tree is not None else []:
        if isinstance(node, ast.Raise) and node.lineno >= 2:
            m = _STUB_LINE.match(lines[node.lineno - 2])
            if m:
                stubs.append(m.group("label"))
                drop.update(range(node.lineno - 2, node.end_lineno))
    i = 0
    while i < len(lines):
        if lines[i].lstrip().startswith(_NEEDS):
            while i < len(lines) and lines[i].lstrip().startswith("#"):
                drop.add(i)
                if lines[i].rstrip().endswith("first."):
                    break
                i += 1
        i += 1
    kept = [line for k, line in enumerate(lines) if k not in drop]
    code = "\n".join(kept).strip("\n")
    if not any(line.strip() and not line.lstrip().startswith("#") for line in kept):
        code = "" if stubs else code
    return code, stubs


def _one_line(text: str, n: int = 240) -> str:
    text = " ".join(str(text).split())
    return text if len(text) <= n else text[:n - 1] + "…"


def _still(page: str):
    """An animation player's first frame, as an output with a caption; ``None`` if ``page`` is
    not a player with its frames embedded."""
    import nbformat

    frame = _FIRST_FRAME.search(page) if _PLAYER in page else None
    if frame is None:
        return None
    data = re.sub(r"[\\\s]", "", frame.group("data"))
    count = _FRAMES.search(page)
    what = f"{count.group('n')} frames" if count else "frames"
    caption = f"An animation ({what}): its first frame. The notebook plays it."
    return nbformat.v4.new_output("display_data", data={
        "text/html": f'<img src="data:image/{frame.group("fmt")};base64,{data}" '
                     f'alt="{html.escape(caption)}"><p class="handson-caption">'
                     f"{html.escape(caption)}</p>", "text/plain": caption})


def _outputs(outputs: list, stubs: list[str]) -> list:
    """The outputs the report shows: no widget views or stderr; errors in one line; an
    animation's player as its first frame (a page prints no player)."""
    import nbformat

    kept = []
    for out in outputs:
        kind = out.get("output_type")
        if kind == "stream" and out.get("name") == "stderr":
            continue
        if kind in ("display_data", "execute_result"):
            if "record" in (out.get("metadata", {}).get("handson_lab") or {}):
                continue  # what record(...) shows: the key's name and value
            data = out.get("data", {})
            if _WIDGET in data:
                data = {k: v for k, v in data.items() if k in _IMAGES}
                if not data:
                    continue
                out = nbformat.v4.new_output("display_data", data=data)
            page = data.get("text/html", "")
            still = _still("".join(page) if isinstance(page, list) else str(page))
            if still is not None:
                out = still
        if kind == "error":
            ename, evalue = out.get("ename", ""), out.get("evalue", "")
            if ename == "NotImplementedError" and any(evalue.startswith(f"{s}:") for s in stubs):
                continue  # the stub's own: the exercise shows as not answered
            m = _UNSOLVED.search(evalue)
            if m:
                text, css = (f"Not run: it needs {m.group('name')}, which "
                             f"{m.group('exercise')} did not make."), "handson-stopped"
            else:
                text, css = f"The cell failed: {_one_line(f'{ename}: {evalue}')}", "handson-error"
            out = nbformat.v4.new_output("display_data", data={
                "text/html": f'<div class="{css}">{html.escape(text)}</div>', "text/plain": text})
        kept.append(out)
    return kept


def report_notebook(nb, *, name: str, date: str, module: str | None = None,
                    source: str = "", executed: bool = False, feedback: str | None = None):
    """The report of notebook ``nb`` as a notebook (``nb`` is unchanged): title block, the
    report's :func:`sections` with the student's work, and ``feedback`` (Markdown) at the end.

    Code cells whose input the report hides carry the tag :data:`HIDE_INPUT`; :func:`render`
    removes it. The title block names ``source`` and whether the outputs are the saved ones
    or those of a run just made (``executed``).
    """
    import nbformat

    cells = nb["cells"]
    module = module or next((exercise_of(nbgrader_meta(c)["grade_id"])[0] for c in cells
                             if _label(c)), None)
    title = next((line[2:].strip() for c in cells if c["cell_type"] == "markdown"
                  for line in _source(c).split("\n") if line.startswith("# ")), "Report")
    meta = nb.get("metadata", {}).get("handson_lab") or {}
    course = meta.get("course") or COURSE
    out = nbformat.v4.new_notebook(metadata={k: copy.deepcopy(v) for k, v in
                                             nb.get("metadata", {}).items()
                                             if k in ("kernelspec", "language_info")})
    out.metadata["title"] = f"{title} — {name}"
    out.metadata["handson_lab"] = {"report": True, "module": module}
    body: list = []
    unanswered: list[str] = []
    for heading, indices in sections(nb):
        for i in indices:
            cell = cells[i]
            if (cell.get("metadata", {}).get("handson_lab") or {}).get("placeholders"):
                continue
            label = _label(cell)
            gmeta = nbgrader_meta(cell)
            if cell["cell_type"] == "markdown":
                text = _source(cell)
                if gmeta.get("solution") and label:
                    text = "\n".join(line for line in text.split("\n")
                                     if line.strip() not in (BEGIN, END))
                    rest = text.replace(f"**{label}** — {TEXT_STUB}", "").replace(TEXT_STUB, "")
                    if not rest.strip():
                        _add(body, _missing(label, "the written answer"))
                        unanswered.append(label)
                        continue
                    text = rest
                new = nbformat.v4.new_markdown_cell(text)
                if cell.get("attachments"):
                    new["attachments"] = copy.deepcopy(cell["attachments"])
                body.append(new)
            elif cell["cell_type"] == "code":
                tree = parse_code(_source(cell))
                if tree is not None and tree.body and all(map(_records_only, tree.body)):
                    continue  # a cell of record(...) calls only: the grader's, not the report's
                code, stubs = _shown_code(_source(cell))
                outputs = _outputs(cell.get("outputs", []), stubs)
                for s in dict.fromkeys(stubs):
                    _add(body, _missing(s, "the code"))
                    unanswered.append(s)
                if gmeta.get("solution") and code:
                    new = nbformat.v4.new_code_cell(code, outputs=outputs)
                elif outputs:
                    new = nbformat.v4.new_code_cell("", outputs=outputs)
                    new.metadata["tags"] = [HIDE_INPUT]
                else:
                    continue
                body.append(new)
    done = list(dict.fromkeys(unanswered))
    out.metadata["handson_lab"]["unanswered"] = done
    lines = [f"# {html.escape(title)}", "", f'<div class="handson-title">',
             f"<p><b>Course:</b> {html.escape(course)}</p>",
             f"<p><b>Module:</b> {html.escape(module[1:] if module else '?')}</p>",
             f"<p><b>Student:</b> {html.escape(name)}</p>",
             f"<p><b>Date:</b> {html.escape(date)}</p>",
             f"<p><b>From:</b> {html.escape(source or 'the notebook')}, "
             + ("run just before this report was made" if executed
                else "with the outputs it was saved with") + "</p>",
             "<p><b>Not answered:</b> " + (html.escape(", ".join(done)) if done else "none")
             + "</p>", "</div>"]
    out.cells = [nbformat.v4.new_markdown_cell(_CSS + "\n\n" + "\n".join(lines)), *body]
    if feedback is not None:
        text = re.sub(r"^(#+) ", lambda m: "#" + m.group(1) + " ", feedback, flags=re.M)
        out.cells += [nbformat.v4.new_markdown_cell("## Feedback from the grader"),
                      nbformat.v4.new_markdown_cell(text)]
    return out


def figures(nb) -> int:
    """How many figures a notebook's cells hold: image outputs, and HTML outputs that draw an
    image (an animation's player shows its current frame)."""
    return sum(1 for c in nb["cells"] for out in c.get("outputs", [])
               if any(k in out.get("data", {}) for k in _IMAGES)
               or "<img" in str(out.get("data", {}).get("text/html", "")))


# --- running and rendering ------------------------------------------------------------------

def execute(nb, folder: Path, limits: Limits = Limits()):
    """Run ``nb`` (a copy, returned) in ``folder`` with the grader's time limits, headless.

    Every cell runs even after one fails, as a student who runs them one by one; a cell over
    ``limits.cell_timeout`` is interrupted (its error reads ``Timeout``), and once
    ``limits.notebook_timeout`` is spent, or the kernel has died, the remaining cells are left
    unrun and say so.
    """
    import nbformat
    from nbclient import NotebookClient
    from nbclient.exceptions import DeadKernelError

    class Client(NotebookClient):
        timed_out = False

        async def _async_handle_timeout(self, timeout, cell=None):
            self.timed_out = True
            return await super()._async_handle_timeout(timeout, cell)

    nb = copy.deepcopy(nb)
    budget = {"timeout": limits.cell_timeout}
    client = Client(nb, kernel_name="python3", allow_errors=True, interrupt_on_timeout=True,
                    timeout_func=lambda cell: budget["timeout"], store_widget_state=False,
                    record_timing=False, resources={"metadata": {"path": str(folder)}})
    env = {**os.environ, "HANDSON_LAB_HEADLESS": "1"}
    env.pop("HANDSON_LAB_ANSWERS", None)  # nothing the run records goes anywhere
    stopped = ""
    with client.setup_kernel(env=env, cwd=str(folder)):
        deadline = time.monotonic() + limits.notebook_timeout
        for i, cell in enumerate(nb.cells):
            if cell.cell_type != "code":
                continue
            remaining = deadline - time.monotonic()
            if remaining <= 0 and not stopped:
                stopped = (f"the notebook ran over its time limit "
                           f"({limits.notebook_timeout:g} s)")
            if stopped:
                cell.outputs = [_stopped(f"Not run: {stopped}.")]
                continue
            budget["timeout"] = max(0.5, min(limits.cell_timeout, remaining))
            client.timed_out = False
            try:
                client.execute_cell(cell, i)
            except DeadKernelError:
                stopped = "the kernel died"
                cell.outputs = [_stopped("The kernel died while this cell ran.")]
                continue
            if client.timed_out:
                cell.outputs = [o for o in cell.outputs if o.output_type != "error"] + [
                    nbformat.v4.new_output("error", ename="Timeout", traceback=[],
                                           evalue=f"the cell ran over its time limit "
                                                  f"({budget['timeout']:g} s)")]
    return nb


def _stopped(text: str) -> dict:
    import nbformat

    return nbformat.v4.new_output("display_data", data={
        "text/html": f'<div class="handson-stopped">{html.escape(text)}</div>',
        "text/plain": text})


def chromium_path() -> str | None:
    """The Chromium that prints the PDF: ``$HANDSON_BROWSER_CHROMIUM``, Debian's
    ``/usr/bin/chromium``, or one on ``PATH``; ``None`` if there is none."""
    given = os.environ.get("HANDSON_BROWSER_CHROMIUM")
    for candidate in ([given] if given else _CHROMIUMS):
        found = shutil.which(candidate)
        if found:
            return found
    return None


def default_paper() -> str:
    """The paper of the user's locale (``LC_PAPER``, read through glibc's ``locale``): ``"letter"``
    where the locale prints on US Letter (the US, Canada, Mexico, ...), ``"a4"`` elsewhere and
    where it cannot be read (a system without glibc's ``locale``)."""
    try:
        r = subprocess.run(["locale", "-k", "LC_PAPER"], capture_output=True, text=True,
                           timeout=10)
    except (OSError, subprocess.SubprocessError):
        return "a4"
    size = dict(line.split("=", 1) for line in r.stdout.splitlines() if "=" in line)
    try:
        mm = (int(size["width"]), int(size["height"]))
    except (KeyError, ValueError):
        return "a4"
    return next((name for name, (_, dims) in PAPERS.items() if dims == mm), "a4")


def _exporter(fmt: str, chromium: str | None, paper: str = "a4"):
    from nbconvert import HTMLExporter, WebPDFExporter
    from traitlets.config import Config

    config = Config()
    config.TagRemovePreprocessor.enabled = True
    config.TagRemovePreprocessor.remove_input_tags = {HIDE_INPUT}
    config.HTMLExporter.exclude_input_prompt = True
    config.HTMLExporter.exclude_output_prompt = True
    if fmt == "pdf" and _LOCAL_MATHJAX.is_file():  # HTML is read elsewhere: MathJax's CDN
        config.HTMLExporter.mathjax_url = (f"{_LOCAL_MATHJAX.as_uri()}"
                                           "?config=TeX-AMS_CHTML-full,Safe")
    if fmt == "html":
        return HTMLExporter(config=config, template_name="lab")

    class DebianChromiumPDF(WebPDFExporter):
        """webpdf on a given Chromium: nbconvert launches Playwright's own browser build,
        which is never downloaded here, so the launch is handed the executable."""

        def run_playwright(self, html, _postprocess=None):
            from playwright.async_api import BrowserType

            launch = BrowserType.launch

            async def given(browser_type, *args, **kwargs):
                kwargs.setdefault("executable_path", chromium)
                return await launch(browser_type, *args, **kwargs)

            async def print_page(page):  # webpdf's print, on the paper asked for (not Letter)
                return await page.pdf(print_background=True, format=PAPERS[paper][0])

            BrowserType.launch = given
            try:
                return super().run_playwright(html, _postprocess or print_page)
            finally:
                BrowserType.launch = launch

    # Chromium refuses its sandbox to root (a container); the page is the student's own report.
    config.WebPDFExporter.disable_sandbox = hasattr(os, "geteuid") and os.geteuid() == 0
    config.WebPDFExporter.browser_args = ["--disable-gpu", "--disable-background-networking"]
    # the longest wait for MathJax to typeset: nbconvert's 10 s leaves formulas raw on a busy
    # machine (it returns as soon as MathJax is done)
    config.WebPDFExporter.renderers_timeout = 120_000
    return DebianChromiumPDF(config=config)


def render(report, fmt: str = "pdf", chromium: str | None = None, paper: str = "a4") -> bytes:
    """``report`` (from :func:`report_notebook`) as PDF or HTML bytes, through nbconvert; the
    PDF on ``paper`` (a key of :data:`PAPERS`)."""
    if fmt not in ("pdf", "html"):
        raise ReportError(f"unknown format {fmt!r}: pdf or html")
    if paper not in PAPERS:
        raise ReportError(f"unknown paper {paper!r}: " + " or ".join(PAPERS))
    if fmt == "pdf" and chromium is None:
        raise ReportError("no Chromium to print the PDF: install chromium (Debian: apt-get "
                          "install chromium) or set HANDSON_BROWSER_CHROMIUM, or give "
                          "--format html")
    body, _ = _exporter(fmt, chromium, paper).from_notebook_node(report)
    return body if isinstance(body, bytes) else body.encode("utf-8")


def today() -> str:
    """Today's date, as the title block gives it (``2026-12-22``)."""
    return _dt.date.today().isoformat()


# --- the command ----------------------------------------------------------------------------

def add_arguments(parser) -> None:
    """The arguments of ``handson-lab report`` (:mod:`handson_lab.cli`)."""
    parser.add_argument("notebook", type=Path, help="the solved (or partly solved) notebook")
    parser.add_argument("--out", type=Path, help="output folder (default: the notebook's)")
    parser.add_argument("--name", help="the student's name (default: the notebook's metadata "
                                       "authors)")
    parser.add_argument("--date", help="the date in the title block (default: today)")
    parser.add_argument("--format", choices=["pdf", "html"], default="pdf",
                        help="pdf (printed by Chromium; the default) or html")
    parser.add_argument("--paper", choices=list(PAPERS),
                        help="the PDF's paper (default: the locale's, LC_PAPER; a4 if it names "
                             "neither)")
    parser.add_argument("--execute", action="store_true",
                        help="run the notebook first, in its folder, instead of using its saved "
                             "outputs (the notebook file is not changed)")
    parser.add_argument("--timeout", type=float, default=Limits.cell_timeout,
                        help="with --execute: time limit per cell, s (as grade's)")
    parser.add_argument("--notebook-timeout", type=float, default=Limits.notebook_timeout,
                        help="with --execute: time limit for the notebook, s (as grade's)")
    parser.add_argument("--with-feedback", type=Path, metavar="FILE",
                        help="append this feedback file (grade's DIR/feedback/<submission>.md)")
    parser.add_argument("--force", action="store_true", help="replace a report already there")


def _student_name(nb, given: str | None) -> str:
    authors = nb.get("metadata", {}).get("authors") or []
    names = [str(a.get("name", "")).strip() for a in authors if isinstance(a, dict)]
    return (given if given is not None else ", ".join(n for n in names if n)).strip()


def report_command(parser, args) -> int:
    """``handson-lab report``: check the arguments, then write ``DIR/<notebook>-report.pdf``."""
    import nbformat

    from .grading import submission_module

    check_notebooks(parser, [args.notebook])
    nb = nbformat.read(args.notebook, as_version=4)
    name = _student_name(nb, args.name)
    if not name:
        parser.error('--name: the notebook\'s metadata names no author: give --name "Your Name"')
    try:
        limits = Limits(args.timeout, args.notebook_timeout)
    except ValueError as exc:
        parser.error(str(exc))
    feedback = None
    if args.with_feedback is not None:
        if not args.with_feedback.is_file():
            parser.error(f"--with-feedback {args.with_feedback}: no such file")
        try:
            feedback = args.with_feedback.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            parser.error(f"--with-feedback {args.with_feedback}: not a readable text file "
                         f"({exc})")
    folder = args.out if args.out is not None else args.notebook.parent
    target = folder / f"{args.notebook.stem}-report.{args.format}"
    why = refusal([target], args.force)
    if why:
        return fail("report", why)
    chromium = chromium_path() if args.format == "pdf" else None
    if args.format == "pdf" and chromium is None:
        return fail("report", "no Chromium to print the PDF: install chromium (Debian: apt-get "
                              "install chromium) or set HANDSON_BROWSER_CHROMIUM; or give "
                              "--format html")
    out_dir(parser, folder)
    paper = args.paper or (default_paper() if args.format == "pdf" else "a4")
    if args.execute:
        print(f"running {args.notebook} ({limits.cell_timeout:g} s a cell, "
              f"{limits.notebook_timeout:g} s in all) ...", flush=True)
        nb = execute(nb, args.notebook.resolve().parent, limits)
    doc = report_notebook(nb, name=name, date=args.date or today(),
                          module=submission_module(nb, args.notebook), source=args.notebook.name,
                          executed=args.execute, feedback=feedback)
    try:
        data = render(doc, args.format, chromium, paper)
    except (RuntimeError, ImportError) as exc:  # nbconvert and Playwright say what failed
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        return fail("report", f"the {args.format.upper()} could not be made: {first}")
    target.write_bytes(data)
    missing = doc.metadata["handson_lab"]["unanswered"]
    on = f" ({PAPERS[paper][0]})" if args.format == "pdf" else ""
    print(f"wrote {target}{on}: {figures(doc)} figure(s); not answered: "
          + (", ".join(missing) if missing else "none"))
    return 0
