"""The layout's rules, checked on the import statements of every source file (parsed with ast).

* Reporting lays out measurements, it does not make them: no module of ``drake_grasp/reporting/``
  or ``analysis/`` imports the stages that sample, pair, simulate or build
  (``drake_grasp.simulation``, ``.sampling``, ``.pairing``, ``.pipeline``); they ask
  ``drake_grasp.evaluation`` for measurements.
* A package's private (underscore) modules are its own: no module of ``drake_grasp/``,
  ``analysis/`` or ``benchmarks/`` imports another package's ``_private`` module.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MEASURING = ("simulation", "sampling", "pairing", "pipeline")
SCANNED = ("drake_grasp", "analysis", "benchmarks")


def module_name(path: Path) -> str:
    """The dotted name of a source file ("drake_grasp.reporting.report", "analysis.tables")."""
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def imported_modules(path: Path, name: str | None = None) -> list[tuple[int, str]]:
    """(line, module) of every import in a file, functions' lazy imports included.

    ``from a.b import c`` yields both "a.b" and "a.b.c" (c may be a module); relative imports
    are resolved against the file's package (``name``: the file's dotted module name, by
    default from its place in the repository).
    """
    tree = ast.parse(path.read_text(), filename=str(path))
    package = name or module_name(path)
    if path.name != "__init__.py":
        package = package.rpartition(".")[0]
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")
                anchor = anchor[: len(anchor) - (node.level - 1)]
                base = ".".join([*anchor, base] if base else anchor)
            found.append((node.lineno, base))
            found += [(node.lineno, f"{base}.{alias.name}") for alias in node.names]
    return found


def sources(*folders: str) -> list[Path]:
    return sorted(p for folder in folders for p in (ROOT / folder).rglob("*.py"))


def test_the_scan_sees_the_files_and_their_imports():
    files = sources(*SCANNED)
    assert len(files) > 50
    imports = {m for _, m in imported_modules(ROOT / "drake_grasp" / "reporting" / "report.py")}
    assert "drake_grasp.evaluation.measurements" in imports  # parsed, not grepped


@pytest.mark.parametrize("folder", ["drake_grasp/reporting", "analysis"])
def test_reporting_and_analysis_do_not_import_the_measuring_stages(folder):
    banned = tuple(f"drake_grasp.{stage}" for stage in MEASURING)
    offences = [
        f"{path.relative_to(ROOT)}:{line}: imports {module}"
        for path in sources(folder)
        for line, module in imported_modules(path)
        if any(module == b or module.startswith(b + ".") for b in banned)
    ]
    assert not offences, "\n".join(offences)


def is_module(dotted: str) -> bool:
    """Whether a dotted name is a module or package of this repository (not a name in one)."""
    base = ROOT.joinpath(*dotted.split("."))
    return base.with_suffix(".py").is_file() or (base / "__init__.py").is_file()


def private_module_offences(path: Path, name: str | None = None) -> list[str]:
    """Imports in ``path`` of a private module of a package ``path`` is not inside.

    ``from pkg.mod import _name`` of a private function or class is not a private module and
    is left to review.
    """
    importer = name or module_name(path)
    shown = path.relative_to(ROOT) if name is None else path.name
    offences = []
    for line, module in imported_modules(path, importer):
        parts = module.split(".")
        if parts[0] != "drake_grasp":
            continue
        for k, part in enumerate(parts):
            if part.startswith("_") and not (part.startswith("__") and part.endswith("__")):
                owner = ".".join(parts[:k])
                private = ".".join(parts[: k + 1])
                if is_module(private) and not importer.startswith(owner + "."):
                    offences.append(f"{shown}:{line}: imports {module}")
                break
    return offences


def test_no_module_imports_another_packages_private_module():
    offences = [o for path in sources(*SCANNED) for o in private_module_offences(path)]
    assert not offences, "\n".join(offences)


def test_the_rules_catch_what_they_forbid(tmp_path):
    # The checks themselves, on a file written to break them as if it were a reporting module:
    # a private module of another package imported lazily in a function, a relative import of
    # a stage, and a private function (not a module) of another package, which is allowed.
    probe = tmp_path / "probe.py"
    text = "def f():\n    from drake_grasp.stability import _second_order_cone\n"
    text += "from ..simulation import LiftConfig\n"
    text += "from drake_grasp.stability.bounded_cone import _components\n"
    probe.write_text(text)
    name = "drake_grasp.reporting.probe"
    assert "drake_grasp.simulation" in [m for _, m in imported_modules(probe, name)]
    assert private_module_offences(probe, name) == [
        "probe.py:2: imports drake_grasp.stability._second_order_cone"
    ]
    inside = ROOT / "drake_grasp" / "stability" / "force_closure.py"
    assert private_module_offences(inside) == []  # a package's own private modules are fine
