"""``drake-grasp simulate FILE --index I``: one pair's lift episode, in Meshcat or as an HTML file.

FILE is a grasp file (HDF5: ours, DG16M or DA2, read by ``drake_grasp.dataset``), whose object
and grippers are taken from the file as ``drake-grasp evaluate`` does (``--mesh`` supplies a mesh
the file names but this machine lacks); or an ``.npz`` with an array ``X_WG`` (N, 2, 4, 4), or a
``.json`` object with a list ``X_WG``, the object then given by ``--object NAME [--seed S]`` or
``--mesh PATH``. Pair readers for the latter are looked up by suffix in ``PAIR_READERS``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from drake_grasp.commands.common import non_negative_int, positive_float, print_json


def read_npz_pairs(path: Path) -> np.ndarray:
    """Reads the array ``X_WG`` (N, 2, 4, 4) of an ``.npz`` file."""
    with np.load(path) as data:
        if "X_WG" not in data:
            raise ValueError(f"'{path}' has no array 'X_WG' (arrays: {', '.join(data.files)})")
        return np.asarray(data["X_WG"], dtype=float)


def read_json_pairs(path: Path) -> np.ndarray:
    """Reads the list ``X_WG`` (N, 2, 4, 4) of a ``.json`` object."""
    content = json.loads(path.read_text())
    if not isinstance(content, dict) or "X_WG" not in content:
        raise ValueError(f"'{path}' must be a JSON object with a key 'X_WG'")
    return np.asarray(content["X_WG"], dtype=float)


# File suffix -> reader of the (N, 2, 4, 4) pairs of files that do not name their object.
PAIR_READERS = {".npz": read_npz_pairs, ".json": read_json_pairs}
GRASP_FILE_SUFFIXES = (".h5", ".hdf5")


def read_pairs(path: str | Path) -> np.ndarray:
    """Reads grasp pairs X_WG (N, 2, 4, 4) from a file, by its suffix."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"grasp file '{path}' does not exist")
    reader = PAIR_READERS.get(path.suffix.lower())
    if reader is None:
        raise ValueError(
            f"grasp file '{path}': unknown format '{path.suffix}'; known: "
            f"{', '.join(sorted(PAIR_READERS))}"
        )
    return reader(path)


def _pairs_and_object(args: argparse.Namespace):
    """The object, the (left, right) gripper names and the pairs X_WG (N, 2, 4, 4) of FILE."""
    import drake_grasp as dg

    path = Path(args.file)
    if path.suffix.lower() in GRASP_FILE_SUFFIXES:
        from drake_grasp.evaluation.sources import load_source

        if args.object is not None:
            raise ValueError(f"'{path}' names its object: drop --object (or pass --mesh)")
        if args.scale is not None or args.friction is not None:
            raise ValueError(
                f"'{path}' gives its object's scale and friction: --scale and --friction apply "
                "to .npz/.json pairs"
            )
        source = load_source(path, mesh=args.mesh, grippers=args.gripper and tuple(args.gripper))
        if source.data.X_WG.ndim != 4:
            raise ValueError(f"'{path}' holds single-arm grasps; simulate lifts dual-arm pairs")
        return source.obj, source.gripper_names, source.data.X_WG
    if args.object is None and args.mesh is None:
        raise ValueError(f"'{path}' does not name its object: pass --object NAME or --mesh PATH")
    overrides = {"scale": args.scale, "friction": args.friction}
    overrides = {k: v for k, v in overrides.items() if v is not None}
    obj = (
        dg.load_object(args.object, seed=args.seed, **overrides)
        if args.object is not None
        else dg.load_object(args.mesh, **overrides)
    )
    return obj, tuple(args.gripper or ("panda_hand", "panda_hand")), read_pairs(path)


def register(subparsers) -> None:
    simulate = subparsers.add_parser(
        "simulate",
        help="lift one grasp pair in Drake; show it in Meshcat or write HTML",
        description=__doc__.splitlines()[0],
    )
    simulate.add_argument(
        "file", help="grasp file (.h5: ours, DG16M, DA2), or .npz/.json with X_WG (N, 2, 4, 4)"
    )
    simulate.add_argument("--index", type=non_negative_int, default=0, help="pair to simulate")
    source = simulate.add_mutually_exclusive_group()
    source.add_argument("--object", help="library object the pairs were made for (.npz/.json)")
    source.add_argument("--mesh", help="mesh file the pairs were made for")
    simulate.add_argument("--seed", type=int, default=0, help="library object's seed")
    simulate.add_argument("--mass", type=positive_float, help="object mass override, kg")
    simulate.add_argument(
        "--scale", type=positive_float, help="mesh scale, .npz/.json pairs (0.001 for mm files)"
    )
    simulate.add_argument(
        "--friction", type=positive_float, help="friction coefficient, .npz/.json pairs"
    )
    simulate.add_argument(
        "--gripper",
        nargs=2,
        default=None,
        metavar=("LEFT", "RIGHT"),
        help="left and right gripper models (default: the grasp file's, else panda_hand)",
    )
    simulate.add_argument(
        "--config", metavar="FILE", help="LiftConfig YAML file (default: LiftConfig())"
    )
    simulate.add_argument("--shake", action="store_true", help="add the default shake phase")
    simulate.add_argument("--meshcat", action="store_true", help="show it in Meshcat (localhost)")
    simulate.add_argument("--html", help="write the recording as a self-contained HTML file")
    simulate.add_argument("--json", action="store_true", help="print the outcome as JSON")
    simulate.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    import drake_grasp as dg
    from drake_grasp.evaluation import rigid_pose_mask
    from drake_grasp.files import writable_file
    from drake_grasp.simulation import LiftConfig, ShakeConfig, simulate_pair

    # Every input is checked before the (slow) simulation.
    if args.html:
        writable_file(args.html, flag="--html")
    if args.config and not Path(args.config).is_file():
        raise FileNotFoundError(f"--config '{args.config}' does not exist")
    obj, gripper_names, X_WG = _pairs_and_object(args)
    if X_WG.ndim != 4 or X_WG.shape[1:] != (2, 4, 4):
        raise ValueError(f"'{args.file}': X_WG must have shape (N, 2, 4, 4), got {X_WG.shape}")
    if not 0 <= args.index < len(X_WG):
        raise ValueError(f"--index {args.index} is out of range: '{args.file}' has {len(X_WG)}")
    if args.mass is not None:
        obj = obj.with_mass(args.mass)
    grippers = tuple(dg.load_gripper(g) for g in gripper_names)
    config = LiftConfig.from_yaml(args.config) if args.config else LiftConfig()
    if args.shake and config.shake is None:
        config.shake = ShakeConfig()
    pair = X_WG[args.index]
    outcome = {
        "index": args.index,
        "object": obj.name,
        "grippers": [g.name for g in grippers],
    }
    if not rigid_pose_mask(pair[None])[0]:
        # The evaluator's rule and reason: a pose that is not a rigid transform is not lifted.
        outcome |= {
            "success": False,
            "reason": "invalid_pose",
            "displacement_m": None,
            "rotation_rad": None,
            "simulated_s": 0.0,
        }
        return _print_outcome(args, outcome, note="not simulated: a gripper pose is not rigid")

    meshcat = None
    if args.meshcat:  # --html alone opens no port: its page is written without Meshcat
        from pydrake.geometry import Meshcat, MeshcatParams

        meshcat = Meshcat(MeshcatParams(host="localhost"))
    result = simulate_pair(
        obj,
        grippers,
        pair,
        meshcat=meshcat,
        html=args.html,
        config=config,
        seed=args.seed,
        index=args.index,
    )
    outcome |= {
        "success": bool(result.success[0]),
        "reason": str(result.reason[0]),
        "displacement_m": float(result.displacement[0]),
        "rotation_rad": float(result.rotation[0]),
        "simulated_s": float(result.end_time[0]),
    }
    if args.html:
        outcome["html"] = str(args.html)
    _print_outcome(args, outcome)
    if args.meshcat:
        print(f"Meshcat: {meshcat.web_url()} (the recording replays there)", flush=True)
        if sys.stdin.isatty():
            input("press Enter to quit ")
    return 0


def _print_outcome(args: argparse.Namespace, outcome: dict, *, note: str = "") -> int:
    if args.json:
        print_json(outcome)
        return 0
    moved = ""
    if outcome["displacement_m"] is not None and np.isfinite(outcome["displacement_m"]):
        moved = (
            f" (object moved {1e3 * outcome['displacement_m']:.1f} mm, rotated "
            f"{np.degrees(outcome['rotation_rad']):.2f} deg relative to the grippers; "
            f"{outcome['simulated_s']:.2f} s simulated)"
        )
    print(f"pair {args.index} on {outcome['object']}: {outcome['reason']}{moved}")
    if note:
        print(note)
    if "html" in outcome:
        print(f"wrote {outcome['html']}")
    return 0
