"""The checks of ``generate``'s inputs, made before any sampling: each a one-line error.

A ``--points`` cloud is read and checked as ``load_object`` checks a mesh (finite, (P, 3), in
metres by the same ``MAX_EXTENT_M`` rule, enough points for the model); ``--gripper`` must be
the single-arm checkpoint's; a target region must be finite and on the object; the output file
must be writable and, unless replacing is asked for, new.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from drake_grasp.evaluation.metrics import TG_THRESHOLD_M
from drake_grasp.files import writable_file
from drake_grasp.objects.mesh_loading import MAX_EXTENT_M
from learning.generation.regions import TargetRegion

MIN_CLOUD_SHARE = 0.25
"""A ``--points`` cloud needs at least this share of the model's ``data.num_points``.

The local encoder's features are of k-nearest-neighbour patches at the training density; on a
surface a patch's radius grows as sqrt(num_points / P), so a quarter of the points doubles it.
The line is drawn there by judgement, not by a measurement of sample quality: fewer points give
the model patches more than twice as wide as any it was trained on.
"""

REGION_TOLERANCE_M = TG_THRESHOLD_M
"""How far a target region may lie off the object, m: its points from the object's cloud, a
nearest-points region's centre from the cloud's bounding box (``check_region``).

TG counts a grasp on target when its centre is within this distance (6 cm) of the region; a
region point farther than that from every object point is not where any grasp on the object
can be, so it is a mistake (another frame, other units), not a request.
"""


def cloud_label(points) -> str:
    """How the messages name a cloud: its file as ``--points`` gave it, or "the cloud"."""
    return "the --points cloud" if isinstance(points, np.ndarray) else f"--points '{points}'"


def read_cloud(points: np.ndarray | str | os.PathLike) -> np.ndarray:
    """A ``--points`` cloud, (P, 3) in metres, checked as ``load_object`` checks a mesh.

    Args:
        points: an array, or a ``.npy`` file of one.

    Raises:
        ValueError: the file cannot be read as one array; not (P, 3); rows with NaN or inf;
            larger than ``MAX_EXTENT_M`` (millimetres, as for a mesh). Each names the input.
    """
    label = cloud_label(points)
    if isinstance(points, np.ndarray):
        cloud = points
    else:
        path = Path(points)
        if not path.is_file():
            raise FileNotFoundError(f"{label} does not exist (or is not a file)")
        try:
            cloud = np.load(path, allow_pickle=False)
        except (OSError, ValueError, EOFError) as error:
            raise ValueError(
                f"{label} cannot be read as a .npy array ({type(error).__name__}: {error}); "
                "save the cloud with numpy.save"
            ) from error
        if not isinstance(cloud, np.ndarray):
            raise ValueError(f"{label} holds several arrays (.npz); save the one (P, 3) cloud")
    try:
        cloud = np.asarray(cloud, float)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{label} is not numeric ({error})") from error
    if cloud.ndim != 2 or cloud.shape[1] != 3:
        raise ValueError(f"{label} has shape {cloud.shape}; expected (P, 3) points in metres")
    bad = int(np.count_nonzero(~np.isfinite(cloud).all(axis=1)))
    if bad:
        raise ValueError(f"{label} has {bad} of {len(cloud)} rows with NaN or inf; drop them")
    extent = float(np.ptp(cloud, axis=0).max()) if len(cloud) else 0.0
    if extent > MAX_EXTENT_M:
        raise ValueError(
            f"{label} is {extent:.1f} across, more than {MAX_EXTENT_M:g} m: it is in "
            "millimetres (or centimetres); give the points in metres (divide by 1000, or 100)"
        )
    return cloud


def check_cloud_size(cloud: np.ndarray, num_points: int, *, label: str) -> None:
    """Raises ValueError unless ``cloud`` has at least ``MIN_CLOUD_SHARE`` of ``num_points``."""
    minimum = math.ceil(MIN_CLOUD_SHARE * num_points)
    if len(cloud) < minimum:
        raise ValueError(
            f"{label} has {len(cloud)} points; the model expects {num_points} and accepts "
            f"at least {minimum}"
        )


def check_grippers(asked: Sequence[str] | None, trained: str, ckpt) -> None:
    """Refuses a ``--gripper`` that is not the one a single-arm checkpoint was trained for.

    A CGDF, SE(3)-DiF or VCGS checkpoint learnt the grasps of one gripper: its samples are that
    gripper's, and the file must not name another.

    Raises:
        ValueError: ``asked`` is not (trained, trained) (naming both and the fix).
    """
    if asked is None:
        return
    asked = list(asked)
    if len(asked) != 2 or any(name != trained for name in asked):
        raise ValueError(
            f"--gripper {' '.join(asked)}: checkpoint '{ckpt}' was trained for {trained} only "
            f"(its grasps are {trained}'s); drop --gripper, or train a checkpoint on "
            f"{' and '.join(dict.fromkeys(asked))} data"
        )


def check_output(out, *, overwrite: bool = True) -> Path | None:
    """The output file, checked writable before any sampling (None: no file).

    Args:
        out: the file, or None. overwrite: whether an existing file may be replaced.

    Raises:
        IsADirectoryError: ``out`` is a folder. NotADirectoryError, PermissionError: its folder
            cannot be created or written. FileExistsError: it exists and not ``overwrite``.
    """
    if out is None:
        return None
    out = writable_file(out, flag="--out")
    if out.exists() and not overwrite:
        raise FileExistsError(
            f"--out '{out}' exists; pass --overwrite to replace it, or choose another file"
        )
    return out


def check_region(region: TargetRegion, cloud: np.ndarray) -> None:
    """Refuses a region that is not finite or not on the object.

    A points region's points are the part itself (guidance encodes them, TG measures to them):
    each must lie within ``REGION_TOLERANCE_M`` of the object's cloud. The centre of a
    nearest-points region only picks the cloud points nearest to it (an empty bucket's middle
    picks its floor): it must lie within the cloud's bounding box grown by that tolerance. A
    ball or box must hold a cloud point (``TargetRegion.part``).

    Raises:
        ValueError: NaN or inf in the region; a point too far from the object (naming it,
            its distance and the tolerance).
    """
    fields = (region.points, region.low, region.high, region.centre, region.radius)
    values = [np.asarray(v, float).reshape(-1) for v in fields if v is not None]
    label = describe_region(region)
    if not all(np.isfinite(v).all() for v in values):
        raise ValueError(f"target region {label} has NaN or inf coordinates")
    cloud = np.asarray(cloud, float)
    fix = "give the region in metres in the object's frame"
    if region.points is not None:
        from scipy.spatial import cKDTree

        points = np.asarray(region.points, float).reshape(-1, 3)
        distance, _ = cKDTree(cloud).query(points)
        worst = int(np.argmax(distance))
        if distance[worst] > REGION_TOLERANCE_M:
            raise ValueError(
                f"target region {label}: point ({_point(points[worst])}) is "
                f"{distance[worst]:.2f} m from the object, more than {REGION_TOLERANCE_M:g} m "
                f"(TG's threshold); {fix}"
            )
    elif region.centre is not None and region.radius is None:
        low, high = cloud.min(axis=0), cloud.max(axis=0)
        centre = np.asarray(region.centre, float)
        outside = float(np.linalg.norm(np.maximum(0.0, np.maximum(low - centre, centre - high))))
        if outside > REGION_TOLERANCE_M:
            raise ValueError(
                f"target region {label} is {outside:.2f} m outside the object's bounding box, "
                f"more than {REGION_TOLERANCE_M:g} m (TG's threshold); {fix}"
            )


def _point(p_W: np.ndarray) -> str:
    return ", ".join(f"{v:.3g}" for v in p_W)


def describe_region(region: TargetRegion) -> str:
    """A region as the command line writes it (points: their count)."""

    def text(values) -> str:
        return ",".join(f"{v:g}" for v in np.asarray(values, float).reshape(-1))

    if region.points is not None:
        return f"of {len(np.asarray(region.points).reshape(-1, 3))} points"
    if region.low is not None:
        return f"'box:{text(region.low)},{text(region.high)}'"
    if region.radius is not None:
        return f"'{text(region.centre)},{region.radius:g}'"
    return f"'{text(region.centre)}'"
