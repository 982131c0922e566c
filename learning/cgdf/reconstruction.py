"""SDF reconstruction metric (thesis Table 3.2, first row): the SDF head's surface vs the true mesh.

The model's SDF head (channel 0 of the feature net at diffusion time 0) is evaluated on a grid
of cubic cells around the object's cloud, its zero level set is extracted by marching cubes
(``skimage.measure.marching_cubes``), and points sampled uniformly on that surface and on the
true mesh are compared by the symmetric Chamfer distance.

Chamfer convention (``chamfer_distance``): the mean of the two directed mean Euclidean
distances, (mean_a min_b |a - b| + mean_b min_a |b - a|) / 2, in the units of the points: metres
here; ``ReconstructionResult.chamfer_mm`` gives millimetres. Distances are not squared. The
thesis does not state its convention or unit (14.04 vs 60.21): compare its ratio, not its
values. Everything is in the object frame W, metres.

Distances to the nearest *sample* of the other surface overestimate those to the surface: two
independent samplings of one surface of area A with N points each score about
0.5 sqrt(A / N) (0.4 mm for A = 0.07 m^2 and the default N = 100000), the metric's floor.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np
import torch
import trimesh
from scipy.spatial import cKDTree

import drake_grasp
from learning.generation.objects import object_cloud
from learning.training.loop import checkpoint_learner, load_checkpoint

DEFAULT_RESOLUTION = 128
DEFAULT_MARGIN_M = 0.05
DEFAULT_SURFACE_SAMPLES = 100000
GRID_BATCH = 32768


@dataclass
class ReconstructionResult:
    """The SDF head's surface of one object and its Chamfer distance to the true mesh.

    Attributes:
        chamfer: m, symmetric Chamfer distance (``chamfer_distance``).
        predicted_to_true: m, mean distance from the predicted surface's samples to the true's.
        true_to_predicted: m, mean distance from the true surface's samples to the predicted's.
        predicted: the zero level set (W, m). true_mesh: the object's mesh (W, m).
        cell_size: m, the grid's cell edge. learner: the checkpoint's learner ("" without one).
        object_name: e.g. "bar_s100".
    """

    chamfer: float
    predicted_to_true: float
    true_to_predicted: float
    predicted: trimesh.Trimesh
    true_mesh: trimesh.Trimesh
    cell_size: float
    learner: str = ""
    object_name: str = ""

    @property
    def chamfer_mm(self) -> float:
        """The symmetric Chamfer distance in millimetres."""
        return 1000.0 * self.chamfer


def directed_mean_distance(points_a: np.ndarray, points_b: np.ndarray) -> float:
    """Mean over the points of a of the Euclidean distance to the nearest point of b."""
    points_a, points_b = _points(points_a, "points_a"), _points(points_b, "points_b")
    distances, _ = cKDTree(points_b).query(points_a, k=1)
    return float(np.mean(distances))


def chamfer_distance(points_a: np.ndarray, points_b: np.ndarray) -> float:
    """Symmetric Chamfer distance of two point sets, in their units (not squared).

    (mean_a min_b |a - b| + mean_b min_a |b - a|) / 2.

    Args:
        points_a: (A, 3). points_b: (B, 3).

    Raises:
        ValueError: an empty set or one that is not (N, 3).
    """
    return 0.5 * (
        directed_mean_distance(points_a, points_b) + directed_mean_distance(points_b, points_a)
    )


def _points(points: np.ndarray, name: str) -> np.ndarray:
    points = np.asarray(points, float)
    if points.ndim != 2 or points.shape[1] != 3 or len(points) == 0:
        raise ValueError(f"{name}: expected a non-empty (N, 3) array, got shape {points.shape}")
    return points


def grid_points(
    bounds: np.ndarray, resolution: int
) -> tuple[np.ndarray, tuple[int, int, int], float]:
    """A grid of cubic cells covering ``bounds``: its points, shape and cell edge.

    Args:
        bounds: (2, 3) lower and upper corner (W, m).
        resolution: grid points along the longest side (>= 2); the other sides get as many as
            the same cell edge needs to cover them.

    Returns:
        (points (X Y Z, 3) in C order, (X, Y, Z), cell edge m); the first point is bounds[0].
    """
    if resolution < 2:
        raise ValueError(f"resolution must be at least 2, got {resolution}")
    bounds = np.asarray(bounds, float)
    extent = bounds[1] - bounds[0]
    if not (extent > 0).all():
        raise ValueError(f"bounds must have a positive extent on every axis, got {bounds}")
    cell = float(extent.max()) / (resolution - 1)
    shape = tuple(int(n) for n in np.ceil(extent / cell - 1e-9).astype(int) + 1)
    axes = [bounds[0, i] + cell * np.arange(shape[i]) for i in range(3)]
    points = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    return points, shape, cell


def sdf_on_points(model, cloud: np.ndarray, points: np.ndarray, *, batch: int = GRID_BATCH):
    """(S,) the model's SDF head (m, positive outside) at (S, 3) points in W, given its cloud.

    ``model`` is anything with CGDF's ``encode(clouds (1, P, 3)) -> context`` and
    ``sdf(context, points (1, S, 3)) -> (1, S)``, in eval mode; the cloud is encoded once and
    the points go through in batches of ``batch``.
    """
    parameter = next(iter(model.parameters()), None) if hasattr(model, "parameters") else None
    device = parameter.device if parameter is not None else torch.device("cpu")
    cloud_t = torch.as_tensor(np.asarray(cloud), dtype=torch.float32, device=device)[None]
    values = []
    with torch.no_grad():
        context = model.encode(cloud_t)
        for start in range(0, len(points), batch):
            chunk = torch.as_tensor(
                points[start : start + batch], dtype=torch.float32, device=device
            )[None]
            values.append(model.sdf(context, chunk)[0].double().cpu().numpy())
    return np.concatenate(values)


def predicted_surface(
    model,
    cloud: np.ndarray,
    resolution: int = DEFAULT_RESOLUTION,
    *,
    margin: float = DEFAULT_MARGIN_M,
    bounds: np.ndarray | None = None,
    batch: int = GRID_BATCH,
) -> trimesh.Trimesh:
    """The zero level set of the model's SDF head around a cloud, by marching cubes.

    Args:
        model: a CGDF (or SE(3)-DiF) in eval mode, or any object with its ``encode`` and
            ``sdf`` (``sdf_on_points``).
        cloud: (P, 3) the object's cloud in W, m (what the model is conditioned on).
        resolution: grid points along the longest side of the box (cubic cells). The cell must
            be well below the object's thinnest part: 128 gives ~1 cm on the 1.09 m bar (6.7 cm
            thick), where the Chamfer distance of a ``small`` CGDF has converged (64 doubles it).
        margin: m, the box is the cloud's bounds grown by this on every side.
        bounds: (2, 3) the box instead (W, m).
        batch: grid points per forward pass.

    Returns:
        The surface in W, m, faces wound with outward normals (the SDF grows outwards);
        ``metadata["cell_size"]`` is the grid's cell edge, m.

    Raises:
        ValueError: the SDF head does not change sign in the box (no surface to extract).
    """
    from skimage.measure import marching_cubes

    cloud = _points(cloud, "cloud")
    if bounds is None:
        bounds = np.stack([cloud.min(0) - margin, cloud.max(0) + margin])
    points, shape, cell = grid_points(bounds, resolution)
    volume = sdf_on_points(model, cloud, points, batch=batch).reshape(shape)
    low, high = float(volume.min()), float(volume.max())
    if not low < 0.0 < high:
        raise ValueError(
            f"the SDF head has no zero level set in the box (values {low:.4g}..{high:.4g} m on "
            f"a {shape} grid): the model is untrained or the box misses the object; train "
            "longer or pass wider bounds"
        )
    # "descent" winds the faces with outward normals for an SDF that grows outwards.
    vertices, faces, _, _ = marching_cubes(
        volume, level=0.0, spacing=(cell, cell, cell), gradient_direction="descent"
    )
    surface = trimesh.Trimesh(vertices + np.asarray(bounds, float)[0], faces, process=False)
    surface.metadata["cell_size"] = cell
    return surface


def surface_chamfer(
    mesh_a: trimesh.Trimesh,
    mesh_b: trimesh.Trimesh,
    *,
    samples: int = DEFAULT_SURFACE_SAMPLES,
    seed: int = 0,
) -> tuple[float, float, float]:
    """(Chamfer, a-to-b, b-to-a) of ``samples`` points uniform on each surface (m), seeded."""
    rng = np.random.default_rng(seed)
    points_a, _ = trimesh.sample.sample_surface(mesh_a, samples, seed=rng)
    points_b, _ = trimesh.sample.sample_surface(mesh_b, samples, seed=rng)
    a_to_b = directed_mean_distance(points_a, points_b)
    b_to_a = directed_mean_distance(points_b, points_a)
    return 0.5 * (a_to_b + b_to_a), a_to_b, b_to_a


def reconstruction_chamfer(
    ckpt: str | os.PathLike,
    *,
    object: str | None = None,  # noqa: A002 (as generate's)
    object_seed: int = 0,
    mesh: str | os.PathLike | None = None,
    scale: float | None = None,
    resolution: int = DEFAULT_RESOLUTION,
    margin: float = DEFAULT_MARGIN_M,
    samples: int = DEFAULT_SURFACE_SAMPLES,
    seed: int = 0,
    device: str = "cpu",
) -> ReconstructionResult:
    """The Chamfer distance of a checkpoint's SDF surface on one object to its true mesh.

    The model sees the object's cloud as ``generate`` draws it (``data.num_points`` points,
    ``seed``); the held-out instances of Table 3.2 are library objects with held-out seeds.

    Args:
        ckpt: a CGDF or SE(3)-DiF checkpoint (``drake-grasp train``).
        object: library name, with ``object_seed``; or ``mesh`` (with ``scale``).
        resolution, margin: of the grid (``predicted_surface``).
        samples: points sampled on each surface for the Chamfer distance.
        seed: of the cloud and the surface samples. device: "cpu", "cuda" or "auto".

    Raises:
        ValueError: not exactly one of object and mesh; no zero level set.
        FileNotFoundError: no checkpoint.
    """
    if (object is None) == (mesh is None):
        raise ValueError("give one of object= and mesh=")
    model, config, state = load_checkpoint(ckpt, device=device)
    if object is not None:
        obj = drake_grasp.load_object(object, seed=object_seed)
        name = f"{object}_s{object_seed}"
    else:
        obj = drake_grasp.load_object(mesh, scale=scale)
        name = os.path.splitext(os.path.basename(str(mesh)))[0]
    cloud = object_cloud(obj, config.data.num_points, seed)
    surface = predicted_surface(model, cloud, resolution, margin=margin)
    chamfer, forward, backward = surface_chamfer(surface, obj.mesh, samples=samples, seed=seed)
    return ReconstructionResult(
        chamfer=chamfer,
        predicted_to_true=forward,
        true_to_predicted=backward,
        predicted=surface,
        true_mesh=obj.mesh,
        cell_size=surface.metadata["cell_size"],
        learner=checkpoint_learner(state),
        object_name=name,
    )
