"""Package attributes imported on first use (PEP 562), so that importing a package stays cheap.

Why: a lift worker process (spawned, so it re-imports the caller's main script) should import
only Drake and the simulation, not trimesh and scipy (about 0.6 s of a 1 s ``import
drake_grasp``), and ``import drake_grasp as dg`` at the top of a user's script is what such a
worker re-runs. With lazy exports ``dg.GraspScene`` still works: the first access imports the
module that defines it.
"""

from __future__ import annotations

import importlib
import importlib.util
from collections.abc import Callable


def lazy_exports(
    package: str, exports: dict[str, str]
) -> tuple[Callable[[str], object], Callable[[], list[str]]]:
    """The module-level ``__getattr__`` and ``__dir__`` of a package with lazy exports.

    Args:
        package: the package's ``__name__``.
        exports: public attribute name -> the module that defines it (absolute name).

    Returns:
        ``(__getattr__, __dir__)`` to assign in the package's ``__init__``. An export is
        imported on first access and then cached in the package's namespace; any other name
        that is a submodule of the package is imported as ``import package.name`` would.
    """

    def get_attribute(name: str) -> object:
        module_name = exports.get(name)
        if module_name is not None:
            value = getattr(importlib.import_module(module_name), name)
        elif not name.startswith("__") and importlib.util.find_spec(f"{package}.{name}"):
            value = importlib.import_module(f"{package}.{name}")
        else:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        namespace = importlib.import_module(package).__dict__
        namespace[name] = value
        return value

    def list_attributes() -> list[str]:
        return sorted({*importlib.import_module(package).__dict__, *exports})

    return get_attribute, list_attributes
