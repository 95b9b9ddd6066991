"""The docs' numbers come from docs/regenerate.py (issue #12): the marked blocks of the
README and of docs/robustness.md are exactly the rendering of docs/results.json, and the
golden paper walk stored there is what the code walks today."""

from __future__ import annotations

import importlib.util
import json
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
