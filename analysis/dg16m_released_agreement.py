"""How far the released DG16M labels (`dg16m_released`) are from ours (`dg16m`), on data set pairs.

For each data set file of DATA_DIR it relabels the stored contacts of the kept pairs (the
balanced passing / failing sample a data set keeps) under `dg16m` and `dg16m_released`, and
checks `dg16m_released` against an independent port of the released optimiser (CVXPY +
Clarabel: contact frames with z along the outward normal and a random x, moments about the mesh
centroid, ||f|| <= 60 N, ||f_t|| <= 0.4 f_n, 6 kg x 10 m/s^2, residual below 1e-5) on a seeded
subsample. Prints one line per file and the totals.

Usage: PYTHONPATH=. python analysis/dg16m_released_agreement.py DATA_DIR [--port-pairs 150]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import cvxpy as cp
import numpy as np

import drake_grasp as dg
from drake_grasp.dataset import read_grasp_file
from drake_grasp.stability import force_closure


def released_label(p_WC: np.ndarray, n_out_WC: np.ndarray, p_WMc: np.ndarray, rng) -> bool:
    """The label of DG16M's released optimiser for one pair (its formulation, not our code)."""
    blocks = []
    for p, n in zip(p_WC - p_WMc, n_out_WC, strict=True):
        z = n / np.linalg.norm(n)
        x = np.cross(rng.random(3), z)
        x /= np.linalg.norm(x)
        R = np.column_stack([x, np.cross(z, x), z])
        S = np.array([[0, -p[2], p[1]], [p[2], 0, -p[0]], [-p[1], p[0], 0]])
        blocks.append(np.vstack([R, S @ R]))
    G = np.hstack(blocks)
    if np.linalg.matrix_rank(G) != 6:
        return False
    f = [cp.Variable(3) for _ in range(4)]
    constraints = [cp.norm(fi) <= 60 for fi in f] + [cp.SOC(0.4 * fi[2], fi[0:2]) for fi in f]
    w_ext = np.array([0, 0, -60.0, 0, 0, 0])
    residual = sum(G[:, 3 * i : 3 * i + 3] @ f[i] for i in range(4)) + w_ext
    problem = cp.Problem(cp.Minimize(cp.norm(residual)), constraints)
    problem.solve(solver=cp.CLARABEL)
    return bool(problem.value < 1e-5)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("data_dir", type=Path)
    parser.add_argument("--port-pairs", type=int, default=150)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    n = agree = port_n = port_agree = released_and_ours = released_stable = 0
    for path in sorted(args.data_dir.glob("*.h5")):
        data = read_grasp_file(path)
        seed = data.object_seed
        obj = dg.load_object(data.config["object"]["source"], seed=seed)
        ours = force_closure(data.contact_points, data.contact_normals, obj, preset="dg16m")
        released = force_closure(
            data.contact_points, data.contact_normals, obj, preset="dg16m_released"
        )
        same = ours.stable == released.stable
        sub = rng.choice(len(same), min(args.port_pairs, len(same)), replace=False)
        start = time.perf_counter()
        port = np.array(
            [
                released_label(
                    data.contact_points[k], -data.contact_normals[k], obj.mesh.centroid, rng
                )
                for k in sub
            ]
        )
        matches = int((port == released.stable[sub]).sum())
        print(
            f"{path.stem}: {len(same)} kept pairs, dg16m stable {ours.stable.mean():.3f}, "
            f"dg16m_released stable {released.stable.mean():.3f}, agree {same.mean():.4f}; "
            f"port {matches}/{len(sub)} ({time.perf_counter() - start:.0f} s)"
        )
        n += len(same)
        agree += int(same.sum())
        port_n += len(sub)
        port_agree += matches
        released_stable += int(released.stable.sum())
        released_and_ours += int((released.stable & ours.stable).sum())
    print(
        f"total: dg16m_released agrees with dg16m on {agree}/{n} kept pairs "
        f"({100 * agree / n:.1f} %); of the pairs it accepts {released_and_ours}/"
        f"{released_stable} pass dg16m; it agrees with the port of the released optimiser on "
        f"{port_agree}/{port_n}"
    )


if __name__ == "__main__":
    main()
