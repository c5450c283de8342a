"""What a student sees: every notebook's Markdown renders as an outline, and no output is committed.

The Markdown is parsed with markdown-it-py, a CommonMark parser (JupyterLab's renderer follows
CommonMark too). Math is set aside first, as JupyterLab does before it renders Markdown, so that
``$J_1 ... J_2$`` is not read as emphasis.
"""
import json
import re
import subprocess
from pathlib import Path

import pytest
from markdown_it import MarkdownIt

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("[0-9]*.ipynb"))
#: A heading longer than this is a paragraph that lost its way (a prose line is about 100).
MAX_HEADING = 100
_MATH = re.compile(r"\$\$.+?\$\$|\$[^$\n]+\$", re.S)


def outline(cells):
    """``[(level, rendered text)]`` of every heading in the Markdown cells, in order."""
    md = MarkdownIt("commonmark")
    heads = []
    for cell in cells:
        if cell["cell_type"] != "markdown":
            continue
        source = _MATH.sub("MATH", "".join(cell["source"]))
        tokens = md.parse(source)
        for tok, inline in zip(tokens, tokens[1:]):
            if tok.type == "heading_open":
                text = "".join(c.content for c in inline.children if c.type in ("text", "code_inline"))
                literal = "".join(c.content for c in inline.children if c.type == "text")
                heads.append((int(tok.tag[1]), text, literal))
    return heads


def outline_problems(cells):
    """What is wrong with a notebook's outline, as sentences (empty when it reads right)."""
    heads = outline(cells)
    problems = []
    h1 = [t for level, t, _ in heads if level == 1]
    if len(h1) != 1:
        problems.append(f"{len(h1)} H1 headings (one is the title): {h1[:5]}")
    previous = 0
    for level, text, literal in heads:
        if level > previous + 1:
            problems.append(f"H{level} after H{previous} skips a level: {text!r}")
        previous = level
        if len(text) > MAX_HEADING:
            problems.append(f"heading of {len(text)} characters: {text[:60]!r}...")
        for mark in ("#", "**", "`", "__"):
            if mark in literal:
                problems.append(f"literal {mark!r} in heading {text!r}")
    return problems


def _cells(path):
    return json.loads(path.read_text(encoding="utf-8"))["cells"]


def test_there_are_notebooks():
    assert len(NOTEBOOKS) >= 3


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_markdown_outline(path):
    problems = outline_problems(_cells(path))
    assert not problems, f"{path.name}:\n" + "\n".join(problems)


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_exercises_numbered_in_order(path):
    """The H2 sections name the handout's exercises as "Pre-lab N" and "Lab N", in order."""
    heads = [t for level, t, _ in outline(_cells(path)) if level == 2]
    for kind in ("Pre-lab", "Lab"):
        numbers = [int(m.group(1)) for t in heads
                   if (m := re.match(rf"{kind} (\d+)\b(?! \(cont)", t))]
        assert numbers == list(range(1, len(numbers) + 1)), (path.name, kind, numbers)
    assert any(t.startswith("Pre-lab 1") for t in heads), path.name


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_no_bold_left_unrendered(path):
    """A ``**`` that survives rendering shows as two asterisks in JupyterLab."""
    md = MarkdownIt("commonmark")
    for i, cell in enumerate(_cells(path)):
        if cell["cell_type"] != "markdown":
            continue
        for tok in md.parse(_MATH.sub("MATH", "".join(cell["source"]))):
            for child in tok.children or ():
                if child.type == "text":
                    assert "**" not in child.content, (path.name, i, child.content)


def _committed_cells(path):
    """The cells git holds for ``path`` (the index), or the file's outside a git checkout.

    After a JupyterLab session the file on disk may hold outputs; git's clean filter keeps them
    out of the index (tests/test_git_filter.py), and that is what a commit takes."""
    r = subprocess.run(["git", "show", f":{path.relative_to(ROOT).as_posix()}"], cwd=ROOT,
                       capture_output=True, text=True, encoding="utf-8")
    return json.loads(r.stdout)["cells"] if r.returncode == 0 else _cells(path)


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_committed_without_outputs(path):
    for i, cell in enumerate(_committed_cells(path)):
        if cell["cell_type"] == "code":
            assert cell["outputs"] == [], f"{path.name}: cell {i} has outputs"
            assert cell["execution_count"] is None, f"{path.name}: cell {i} has an execution count"


def test_the_check_fails_on_a_notebook_of_hash_lines():
    """Every line commented out with ``# ``, as the notebooks once were, fails the outline."""
    broken = [{"cell_type": "markdown", "source": ["# # Title\n", "#\n", "# Some **bold** prose\n"]},
              {"cell_type": "markdown", "source": ["# ## Section\n", "# more prose\n"]}]
    problems = outline_problems(broken)
    assert any("H1 headings" in p for p in problems)
    assert any("literal '#'" in p for p in problems)
    fixed = [{"cell_type": "markdown", "source": ["# Title\n", "\n", "Some **bold** prose\n"]},
             {"cell_type": "markdown", "source": ["## Section\n", "more $x_1 = y_1$ prose\n"]}]
    assert outline_problems(fixed) == []


#: ``{name:.4g}``: a format field; in a string without the f prefix it shows up as typed.
_FORMAT_FIELD = re.compile(r"\{[A-Za-z_][^{}\n]*:[<>^+ #0-9,.]*[defgs%]\}")


def forgotten_f_prefixes(cells):
    """String literals with a format field but no ``f`` prefix: ``"... {x:.3g} ..."``."""
    import io
    import tokenize

    found = []
    for i, cell in enumerate(cells):
        if cell["cell_type"] != "code":
            continue
        source = "".join(cell["source"])
        if source.lstrip().startswith(("%%", "!")):
            continue
        try:
            tokens = list(tokenize.generate_tokens(io.StringIO(source).readline))
        except (tokenize.TokenError, SyntaxError):
            continue
        for tok in tokens:
            if tok.type != tokenize.STRING:
                continue
            prefix = tok.string[:tok.string.index(tok.string[-1])].lower()
            if "f" not in prefix and _FORMAT_FIELD.search(tok.string) and ".format" not in source:
                found.append((i, tok.string[:70]))
    return found


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_no_format_field_without_f_prefix(path):
    assert forgotten_f_prefixes(_cells(path)) == [], path.name


def test_the_f_prefix_check_finds_a_forgotten_prefix():
    cell = {"cell_type": "code", "source": ['x = 2\n', 'print(f"{x:.3g} V " "and {x:.4g} A")\n']}
    assert [i for i, _ in forgotten_f_prefixes([cell])] == [0]
    cell["source"][1] = 'print(f"{x:.3g} V " f"and {x:.4g} A", r"$\\frac{a}{b}$")\n'
    assert forgotten_f_prefixes([cell]) == []
