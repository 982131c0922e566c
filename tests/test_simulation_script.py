"""README's ``dg.simulate_lift(scene, X_WG)`` in a plain script: no main guard, and piped to stdin.

Spawned worker processes re-run the main script; without an ``if __name__ == "__main__":``
guard that re-run would start the lift again (``BrokenProcessPool`` before the fix), and a
script read from stdin cannot be re-run at all. Both must work as written.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from drake_grasp.simulation.simulate_lift import _under_main_guard

TESTS = Path(__file__).resolve().parent

# Three pairs: more than simulate_lift runs in-process, so the default worker pool starts.
SCRIPT = textwrap.dedent(
    f"""
    import sys
    import tempfile
    from pathlib import Path

    import numpy as np
    import trimesh

    sys.path.insert(0, {str(TESTS)!r})
    import drake_grasp as dg
    from test_simulation_physics import BOX_SIZE, symmetric_pair

    mesh = trimesh.creation.box(BOX_SIZE)
    T = trimesh.transformations.rotation_matrix(0.3, [0, 0, 1])
    T[:3, 3] = [0.1, -0.2, 0.5]
    mesh.apply_transform(T)
    path = Path(tempfile.mkdtemp()) / "box.obj"
    mesh.export(path)
    obj = dg.load_object(path, mass=2.0)
    panda = dg.load_gripper("panda_hand")
    scene = dg.GraspScene(obj, grippers=(panda, panda))
    X_WG = np.stack([symmetric_pair(obj, panda, offset=d) for d in (0.12, 0.09, 0.06)])
    sim = dg.simulate_lift(scene, X_WG, workers=2)
    print("REASONS", sim.reason.tolist())
    """
)


def _check(completed: subprocess.CompletedProcess) -> None:
    assert completed.returncode == 0, completed.stderr[-3000:]
    assert "REASONS ['held', 'held', 'held']" in completed.stdout
    assert "BrokenProcessPool" not in completed.stderr
    assert completed.stdout.count("REASONS") == 1  # the script ran once, not in every worker


@pytest.mark.parametrize("how", ["file", "stdin"])
def test_simulate_lift_works_in_a_plain_script(tmp_path, how):
    if how == "file":
        script = tmp_path / "lift_script.py"
        script.write_text(SCRIPT)
        argv, stdin = [sys.executable, str(script)], None
    else:
        argv, stdin = [sys.executable, "-"], SCRIPT
    completed = subprocess.run(
        argv, input=stdin, capture_output=True, text=True, cwd=tmp_path, timeout=300
    )
    _check(completed)


def test_main_guard_is_found_in_the_syntax_tree(tmp_path):
    script = tmp_path / "guarded.py"
    script.write_text(
        "import os\n"  # 1
        "x = 1\n"  # 2
        "if __name__ == '__main__':\n"  # 3
        "    print(x)\n"  # 4
        "    print(x + 1)\n"  # 5
        "if '__main__' == __name__:\n"  # 6
        "    pass\n"  # 7
        "if __name__ == 'other':\n"  # 8
        "    pass\n"  # 9
    )
    guarded = {line: _under_main_guard(str(script), line) for line in range(1, 10)}
    assert guarded == {1: False, 2: False, 3: False, 4: True, 5: True, 6: False, 7: True,
                       8: False, 9: False}  # fmt: skip
