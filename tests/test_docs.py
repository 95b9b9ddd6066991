"""The docs' numbers come from docs/regenerate.py (issue #12): the marked blocks of the
README and of docs/ are exactly the rendering of docs/results.json (and of the code's
defaults), and the golden paper walk stored there is what the code walks today. And the
README reads in two minutes, the manual holds no lab notes, and its links resolve (issue 31).
"""

from __future__ import annotations

import ast
import importlib
import importlib.util
import json
import re
import sys
from pathlib import Path

import pytest

import biped5

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "docs" / "results.json"


@pytest.fixture(scope="module")
def regenerate():
    spec = importlib.util.spec_from_file_location("regenerate", ROOT / "docs" / "regenerate.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def results():
    if not RESULTS.is_file():
        pytest.fail("docs/results.json is missing: run python docs/regenerate.py")
    return json.loads(RESULTS.read_text())


def test_every_job_has_a_result(regenerate, results):
    assert sorted(results["jobs"]) == sorted(job.name for job in regenerate.JOBS)


def test_the_docs_blocks_are_the_rendering_of_results_json(regenerate, results):
    for path, text in regenerate.render_all(results).items():
        assert (ROOT / path).read_text() == text, f"{path} differs from docs/results.json: run docs/regenerate.py --render"


def test_a_block_is_replaced_and_everything_around_it_kept(regenerate):
    text = "a\n<!-- generated: results (x) -->\nold\n<!-- end generated: results -->\nb\n"
    regenerate.RENDERERS["fake"] = lambda jobs: f"new {jobs['n']}"
    try:
        out = regenerate.render_document(text.replace("results", "fake"), ("fake",), {"n": 3})
    finally:
        del regenerate.RENDERERS["fake"]
    assert out == "a\n<!-- generated: fake (x) -->\nnew 3\n<!-- end generated: fake -->\nb\n"
    empty = "<!-- generated: fake (x) -->\n<!-- end generated: fake -->\n"
    regenerate.RENDERERS["fake"] = lambda jobs: "filled"
    try:
        assert regenerate.render_document(empty, ("fake",), {}) == empty.replace("-->\n<", "-->\nfilled\n<")
    finally:
        del regenerate.RENDERERS["fake"]
    with pytest.raises(SystemExit, match="no '<!-- generated: results"):
        regenerate.render_document("no block\n", ("results",), {})


def test_the_command_shown_is_the_command_run_without_its_output_paths(regenerate):
    job = next(j for j in regenerate.JOBS if j.name == "speed_0.2")
    assert job.shown() == "biped5 walk --duration 10 --speed 0.2"
    argv = job.argvs(Path("w"))[0]
    assert argv[:2] == ["biped5", "walk"] and argv[-2:] == ["--summary-json", "w/speed_0.2.json"]


@pytest.mark.slow
def test_the_golden_paper_walk_is_what_the_code_walks(results):
    """The default 3 s walk stored by docs/regenerate.py, rerun: the same steps (runs are
    deterministic; the tolerance only absorbs another CPU's last-bit differences)."""
    golden = results["jobs"]["paper_walk"]["result"]
    summary = biped5.run_walk(biped5.WalkConfig()).summary
    assert summary["fell"] == golden["fell"] and len(summary["step_lengths"]) == len(golden["step_lengths"])
    assert summary["step_lengths"] == pytest.approx(golden["step_lengths"], abs=1e-3)
    assert summary["mean_speed"] == pytest.approx(golden["mean_speed"], abs=1e-3)
    assert summary["normal_force_min"]["stance"] == pytest.approx(golden["normal_force_min"]["stance"], abs=1.0)


# ------------------------------------------------------------------ the docs as a manual
README = ROOT / "README.md"
#: The two commands a new user needs (the README's first lines show them as they are).
COMMANDS = (
    "python3 -m venv .venv && .venv/bin/pip install . && .venv/bin/biped5 walk --record out/walk.html "
    "--plots out/figs --summary-json out/summary.json --log out/walk.npz",
    'python3 -m venv .venv && .venv/bin/pip install ".[test]" && .venv/bin/python -m pytest -q',
)
NOTES = ROOT / "docs" / "notes"
LAB_WORDS = ("session", "throw-away")
GENERATED = re.compile(r"<!-- generated: (\w+) [^>]*-->\n.*?<!-- end generated: \1 -->", re.S)


def markdown_files(notes: bool = True) -> list[Path]:
    """README.md and every markdown file under docs/ (without docs/notes/ unless ``notes``)."""
    files = [README, *sorted((ROOT / "docs").rglob("*.md"))]
    return [f for f in files if notes or NOTES not in f.parents]


def table_cells(line: str) -> list[str]:
    """The cells of a markdown table row (an escaped \\| stays inside its cell)."""
    return [cell.strip() for cell in re.split(r"(?<!\\)\|", line.strip().strip("|"))]


def test_the_readme_fits_on_two_screens():
    lines = README.read_text().splitlines()
    assert len(lines) <= 150, f"README.md has {len(lines)} lines (at most 150)"
    for number, line in enumerate(lines, 1):
        assert len(line) <= 300, f"README.md line {number} has {len(line)} characters (at most 300)"
        if line.startswith("|"):
            for cell in table_cells(line):
                assert len(cell) <= 300, f"README.md line {number}: a table cell of {len(cell)} characters"


def test_the_readme_shows_the_two_commands_first():
    first = README.read_text().splitlines()[:20]
    for command in COMMANDS:
        assert command in first, f"the README's first 20 lines lack: {command}"


def test_the_model_choices_are_one_line_each():
    text = GENERATED.sub("", (ROOT / "docs" / "model_choices.md").read_text())
    for line in text.splitlines():
        if line.startswith("| C") or line.startswith("| D"):
            assert len(line) <= 300, f"docs/model_choices.md: {line[:12]}... has {len(line)} characters"


def test_no_lab_notes_outside_docs_notes():
    """The manual and the README hold no history: grep -ril session / throw-away finds
    nothing in README.md or docs/ outside docs/notes/ (the renderer's wording included)."""
    files = [README, *(f for f in (ROOT / "docs").rglob("*") if f.is_file() and NOTES not in f.parents
                       and f.suffix not in (".png",))]
    for path in files:
        text = path.read_bytes().decode("utf-8", errors="replace").lower()
        for word in LAB_WORDS:
            assert word not in text, f"{path.relative_to(ROOT)} says '{word}': lab notes go to docs/notes/"


LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")


def relative_links(path: Path) -> list[str]:
    """The relative link targets of a markdown file (no web links, no code spans or blocks)."""
    text = re.sub(r"```.*?```", "", path.read_text(), flags=re.S)
    text = re.sub(r"`[^`\n]*`", "", text)
    return [t for t in LINK.findall(text) if not re.match(r"[a-z]+:", t) and not t.startswith("#")]


def test_the_links_between_docs_resolve():
    for path in markdown_files():
        for target in relative_links(path):
            resolved = (path.parent / target.split("#")[0]).resolve()
            assert resolved.exists(), f"{path.relative_to(ROOT)} links to {target}, which does not exist"


def test_only_the_docs_index_links_into_the_lab_notes():
    index = ROOT / "docs" / "README.md"
    for path in markdown_files(notes=False):
        if path == index:
            continue
        for target in relative_links(path):
            resolved = (path.parent / target.split("#")[0]).resolve()
            assert NOTES != resolved and NOTES not in resolved.parents, (
                f"{path.relative_to(ROOT)} links to the lab notes ({target}): the manual must not rest on them")


def test_every_generated_block_is_rendered(regenerate):
    """A marked block that no DOCUMENTS entry names would never be filled."""
    for path in markdown_files(notes=False):
        names = set(re.findall(r"<!-- generated: (\w+) ", path.read_text()))
        shown = str(path.relative_to(ROOT))
        assert names <= set(regenerate.DOCUMENTS.get(shown, ())), f"{shown}: blocks {names} not all in DOCUMENTS"


def test_the_readme_quickstart_names_what_biped5_has():
    """The Python quickstart compiles, and every biped5 name it uses exists (running it is a
    walk: the notebooks and tests/test_walk.py run those)."""
    text = README.read_text()
    code = re.search(r"## Quickstart \(Python\)\n\n```python\n(.*?)```", text, re.S).group(1)
    tree = ast.parse(code)
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module.startswith("biped5"):
            module = importlib.import_module(node.module)
            for alias in node.names:
                assert hasattr(module, alias.name), f"{node.module} has no {alias.name}"
        elif isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id == "biped5":
            assert hasattr(biped5, node.attr), f"biped5 has no {node.attr}"
