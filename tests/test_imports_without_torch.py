"""The Drake core imports without torch: torch is the ``learning`` extra's, not a dependency.

Every module of ``drake_grasp`` is imported in a fresh interpreter in which importing torch
fails, as it does where torch is not installed; the test fails on the first module that needs
it, with that module's traceback.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap

# Run in a subprocess: this test process may have imported torch already (another test, a
# plugin), and a module imported once is not imported again.
SCRIPT = textwrap.dedent(
    """
    import importlib
    import importlib.abc
    import pkgutil
    import sys


    class BlockTorch(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path=None, target=None):
            if name == "torch" or name.startswith("torch."):
                raise ImportError(f"torch is blocked in this test (import of {name!r})")
            return None


    sys.meta_path.insert(0, BlockTorch())
    try:
        import torch  # noqa: F401
    except ImportError:
        pass
    else:
        raise SystemExit("the torch blocker did not work")

    import drake_grasp


    def reraise(name):
        raise  # walk_packages would skip a package that fails to import


    names = ["drake_grasp"]
    names += [
        info.name
        for info in pkgutil.walk_packages(
            drake_grasp.__path__, prefix="drake_grasp.", onerror=reraise
        )
    ]
    for name in names:
        importlib.import_module(name)
    assert "torch" not in sys.modules, "torch is in sys.modules"
    print(len(names), "modules")
    """
)


def test_every_drake_grasp_module_imports_without_torch():
    result = subprocess.run(
        [sys.executable, "-c", SCRIPT], capture_output=True, text=True, timeout=600
    )
    assert result.returncode == 0, result.stdout + result.stderr
    # A walk that found next to nothing would pass for the wrong reason.
    count = int(result.stdout.split()[-2])
    assert count >= 60, result.stdout
