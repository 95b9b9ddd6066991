"""Package layout: the studies are not the library (the core never imports them)."""

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CORE = sorted((ROOT / "biped5").glob("*.py"))


def test_import_biped5_loads_no_study():
    code = ("import sys, biped5, biped5.log, biped5.scenario, biped5.plots, biped5.cli; "
            "print(sorted(m for m in sys.modules if m.startswith('biped5.studies')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         cwd=ROOT, env={"PYTHONPATH": str(ROOT), "PATH": ""}).stdout
    assert out.strip() == "[]"


def _imported_modules(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            base = "." * node.level + (node.module or "")
            names |= {base} | {f"{base}.{a.name}" if node.module else f"{base}{a.name}" for a in node.names}
        elif isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
    return names


def test_only_the_cli_imports_the_studies():
    assert len(CORE) > 10
    importers = {p.name for p in CORE if any("studies" in name for name in _imported_modules(p))}
    assert importers == {"cli.py"}


def test_the_studies_subcommands_keep_their_names_and_options():
    from biped5.cli import build_parser

    parser = build_parser()
    for argv in (["bench", "--quick", "--states", "3"], ["sweep", "--grid", "paper", "--resume"],
                 ["long-walk", "--duration", "5", "--skip-steps", "1"], ["mismatch", "--modes", "fixed"],
                 ["draws", "--draws", "3", "--spacing", "0.0002"]):
        args = parser.parse_args(argv)
        assert args.func.__module__ == "biped5.studies.cli", argv
