"""The object a generator samples on: a library object, a mesh or a bare cloud, and its cloud.

A library object or a mesh gives ``num_points`` points uniform on its surface, drawn with the
seed (``object_cloud``); a ``--points`` cloud is used as given (``learning.generation.inputs``
checks it). Sampling runs in the object's frame W, so the poses written are X_WG of the object
where it is. ``farthest_point_sampling`` seeds the dual-arm pairing's regions on the cloud.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np
import torch
import trimesh

import drake_grasp
from drake_grasp.dataset.generated import mesh_sha256
from learning.generation.chunks import DEFAULT_CHUNK, chunk_sizes
from learning.generation.inputs import check_cloud_size, check_output, cloud_label, read_cloud
from learning.registry import shipped_checkpoint
from learning.training.loop import load_checkpoint


@dataclass
class GenerationObject:
    """The object a generator samples on, as its generated-grasps file names it.

    Attributes:
        cloud: (P, 3) the cloud the model sees, m in W. name: e.g. "bar_s100" or "cloud".
        object_file: library name, mesh path or "" (a bare cloud). object_seed: library
            dimension seed (-1 otherwise). category: library category, "mesh" or "".
        scale: the mesh scale (1 for a library object or a cloud).
        mesh_sha256: ``drake_grasp.dataset.generated.mesh_sha256`` of the object's mesh as
            loaded ("" for a bare cloud).
        obj: the ``GraspObject`` as loaded, for Drake's check (None for a bare cloud).
    """

    cloud: np.ndarray
    name: str
    object_file: str
    object_seed: int
    category: str
    scale: float
    mesh_sha256: str = ""
    obj: object | None = None


def check_one_object(*, object=None, mesh=None, points=None) -> None:  # noqa: A002
    """Raises ValueError unless exactly one of object, mesh and points is given (naming them)."""
    given = [
        n for n, v in (("object", object), ("mesh", mesh), ("points", points)) if v is not None
    ]
    if len(given) != 1:
        raise ValueError(f"give one of --object, --mesh and --points (got {given or 'none'})")


def generation_object(
    *,
    object: str | None = None,  # noqa: A002 (the command line's --object)
    object_seed: int = 0,
    mesh: str | os.PathLike | None = None,
    scale: float | None = None,
    points: np.ndarray | str | os.PathLike | None = None,
    num_points: int,
    seed: int,
) -> GenerationObject:
    """The object of ``generate``'s --object / --mesh / --points and its seeded cloud.

    A library object or mesh gives ``num_points`` surface points drawn with ``seed``; a cloud
    is used as given (``read_cloud``, with at least ``MIN_CLOUD_SHARE`` of ``num_points``).

    Raises:
        ValueError: not exactly one of the three; a cloud that cannot be used (``read_cloud``,
            ``check_cloud_size``).
    """
    check_one_object(object=object, mesh=mesh, points=points)
    if points is not None:
        cloud = read_cloud(points)
        check_cloud_size(cloud, num_points, label=cloud_label(points))
        return GenerationObject(cloud, "cloud", "", -1, "", 1.0)
    if object is not None:
        obj = drake_grasp.load_object(object, seed=object_seed)
        cloud = object_cloud(obj, num_points, seed)
        name = f"{object}_s{object_seed}"
        digest = mesh_sha256(obj.mesh)
        return GenerationObject(cloud, name, object, object_seed, object, 1.0, digest, obj)
    obj = drake_grasp.load_object(mesh, scale=scale)
    scale_out = 1.0 if scale is None else float(scale)
    cloud = object_cloud(obj, num_points, seed)
    digest = mesh_sha256(obj.mesh)
    return GenerationObject(cloud, Path(mesh).stem, str(mesh), -1, "mesh", scale_out, digest, obj)


def object_cloud(obj, count: int, seed: int) -> np.ndarray:
    """(count, 3) points uniform on a ``GraspObject``'s surface (m, W), seeded."""
    points, _ = trimesh.sample.sample_surface(obj.mesh, count, seed=np.random.default_rng(seed))
    return np.asarray(points, float)


def farthest_point_sampling(points: np.ndarray, k: int) -> np.ndarray:
    """Indices (k,) of farthest-point samples, starting at the point farthest from the mean."""
    points = np.asarray(points, float)
    k = min(k, len(points))
    chosen = [int(np.argmax(np.linalg.norm(points - points.mean(0), axis=1)))]
    distance = np.linalg.norm(points - points[chosen[0]], axis=1)
    for _ in range(k - 1):
        chosen.append(int(np.argmax(distance)))
        distance = np.minimum(distance, np.linalg.norm(points - points[chosen[-1]], axis=1))
    return np.array(chosen, np.int64)


class LoadedGenerator(NamedTuple):
    """A generator's checkpoint and the object it samples on (``load_generator``).

    Attributes:
        ckpt: the checkpoint file. model: its model, in eval mode. config: its config.
        state: the checkpoint record. source: the object and its cloud.
    """

    ckpt: Path
    model: torch.nn.Module
    config: object
    state: dict
    source: GenerationObject


@dataclass(frozen=True)
class GenerationRequest:
    """What every generator is asked beside its own options (``drake-grasp generate``'s shared
    flags); each learner's ``generate(ckpt, **request)`` takes these fields as keywords.

    Attributes:
        n: grasps to deliver (single-arm; with pairs: pairs wanted) or pairs (dual-arm).
        out: the generated-grasps file to write (``.h5``), or None.
        object: a library name, with ``object_seed``; or ``mesh`` (with ``scale``); or
            ``points``, a (P, 3) cloud in m (array or ``.npy``) with no object for the evaluator
            (``generation_object``).
        seed: of the cloud draw and the sampler. device: "cpu", "cuda" or "auto".
        grippers: (left, right) asked for (None: the checkpoint's).
        chunk: chains run at once (``DEFAULT_CHUNK``; memory is one chunk's).
        progress: a tqdm bar on stderr, and for n over one chunk the cost said up front.
        overwrite: whether an existing ``out`` may be replaced (the command: ``--overwrite``).
        raw: write the learner's samples as they are; False (default): where the object's
            mesh is known, keep those Drake's query calls closing and collision-free
            (``learning.generation.checked``; a bare ``points`` cloud is never checked).
    """

    n: int
    out: str | os.PathLike | None = None
    object: str | None = None
    object_seed: int = 0
    mesh: str | os.PathLike | None = None
    scale: float | None = None
    points: np.ndarray | str | os.PathLike | None = None
    seed: int = 0
    device: str = "cpu"
    grippers: Sequence[str] | None = None
    chunk: int = DEFAULT_CHUNK
    progress: bool = False
    overwrite: bool = True
    raw: bool = False


def load_generator(
    ckpt: str | os.PathLike | None, learner: str, request: GenerationRequest
) -> LoadedGenerator:
    """What every ``generate`` starts from: ``learner``'s checkpoint and the object's cloud.

    The chunk, the object arguments and a ``points`` cloud (``read_cloud``) are checked before
    the checkpoint loads, the output file once it has (a checkpoint of another learner is the
    first thing to say); the cloud has the config's ``data.num_points`` points, drawn with the
    request's seed (``generation_object``).

    Args:
        ckpt: the checkpoint; None for the learner's shipped ``small`` one.
        learner: the learner the checkpoint must be of. request: what is asked.

    Raises:
        ValueError: a chunk below 1; not exactly one of object, mesh and points; a cloud that
            cannot be used; a checkpoint of another learner (naming both).
        FileNotFoundError: no checkpoint file (or none shipped for the learner), no cloud file.
        IsADirectoryError, PermissionError, FileExistsError: ``out`` cannot be written.
    """
    chunk_sizes(1, request.chunk)
    points = request.points
    check_one_object(object=request.object, mesh=request.mesh, points=points)
    cloud = None if points is None else read_cloud(points)
    ckpt = shipped_checkpoint(learner) if ckpt is None else Path(ckpt)
    model, config, state = load_checkpoint(ckpt, device=request.device, learner=learner)
    check_output(request.out, overwrite=request.overwrite)
    if cloud is not None:
        check_cloud_size(cloud, config.data.num_points, label=cloud_label(points))
        points = cloud
    source = generation_object(
        object=request.object,
        object_seed=request.object_seed,
        mesh=request.mesh,
        scale=request.scale,
        points=points,
        num_points=config.data.num_points,
        seed=request.seed,
    )
    return LoadedGenerator(ckpt, model, config, state, source)
