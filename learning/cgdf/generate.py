"""Generating grasps with a trained CGDF (or SE(3)-DiF) checkpoint, written as a grasps file.

The object is a library object (name, dimension seed), a mesh file (with a scale), or a bare
point cloud; its cloud of ``data.num_points`` surface points is drawn with the seed. Sampling
runs in the object's frame W (the model centres on the cloud mean itself), so the poses written
are X_WG of the object where it is, and ``drake-grasp evaluate FILE`` scores them as they are.

What is checked before any sampling (``learning.generation_inputs``): the object (a
``--points`` cloud is read and checked like a mesh), the gripper asked against the checkpoint's,
the target regions (finite, on the object) and that the output file can be written. Sampling
runs ``DEFAULT_CHUNK`` chains at a time (``learning.sampling_chunks``), so memory does not grow
with n; a ``progress`` bar shows the chains done and, for n over one chunk, the cost up front.
Pairs: 2 n singles are sampled (n on each of two regions) and paired, each single used once;
where they hold fewer than n collision-free pairs, the shortfall and its reason are stated (the
result's ``shortfall``, printed by the command, and ``meta/config``'s pairs_asked / pairs_made
/ pairs_short), never silent. The file stores the mesh's hash and scale
(``drake_grasp.dataset.generated``) and the target regions, so that ``evaluate`` checks the
object and recomputes TG from the file alone.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np
import torch
import trimesh

import drake_grasp
from drake_grasp.dataset.generated import GeneratedGrasps, mesh_sha256, write_generated_file
from drake_grasp.evaluation.metrics import TG_THRESHOLD_M
from learning.configs import check_learner
from learning.data import file_digest
from learning.generation_inputs import (
    check_cloud_size,
    check_grippers,
    check_output,
    check_region,
    cloud_label,
    read_cloud,
)
from learning.samplers import (
    TargetRegion,
    energy_filter,
    farthest_region_pairs,
    langevin,
    max_energy,
    on_region,
    parse_target_region,
    region_pairs,
)
from learning.sampling_chunks import DEFAULT_CHUNK, SamplingProgress, chunk_sizes
from learning.se3 import nearest_rotation
from learning.trainer import load_checkpoint


@dataclass
class GenerationResult:
    """Generated grasps (W, metres).

    Attributes:
        singles: (M, 4, 4) X_WG after the energy filter. energy: (M,).
        pairs: (N, 2, 4, 4) or None. pairs_energy: (N,) or None.
        cloud: (P, 3) the cloud the model saw. part: (K, 3) the target part or None.
        path: the file written, or None.
        shortfall: why fewer pairs than asked were made, or None (all of them).
    """

    singles: np.ndarray
    energy: np.ndarray
    pairs: np.ndarray | None
    pairs_energy: np.ndarray | None
    cloud: np.ndarray
    part: np.ndarray | None
    path: Path | None
    shortfall: str | None = None


def sample_grasps(
    model,
    cloud: np.ndarray,
    n: int,
    *,
    config,
    seed: int,
    part: np.ndarray | None = None,
    chunk: int = DEFAULT_CHUNK,
    progress: Callable[[int], None] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """n grasps (X_WG (n, 4, 4), energy (n,)) on a cloud, part-guided where ``part`` is given.

    Args:
        model: a CGDF in eval mode. cloud: (P, 3) in W, m. config: its ``CGDFConfig``.
        seed: of the initial poses and the Langevin noise (one stream through the chunks: n up
            to ``chunk`` gives the grasps of one batch of n).
        part: (K, 3) target part in W (eqs. 3.13-3.14: each grasp follows the larger energy).
        chunk: chains run at once (memory is one chunk's). progress: called with each
            chunk's size when it is done.
    """
    device = next(model.parameters()).device
    cloud_t = torch.as_tensor(np.asarray(cloud), dtype=torch.float32, device=device)[None]
    with torch.no_grad():
        whole = model.encode(cloud_t)
        part_context = None
        if part is not None:
            part_t = torch.as_tensor(np.asarray(part), dtype=torch.float32, device=device)[None]
            part_context = model.encode(part_t)

    def energy_in(context):
        def energy(X, t):
            return model.energy(context, X[None], t[None])[0]

        return energy

    energy_fn = energy_in(whole)
    centre = whole.centre[0]
    if part_context is not None:
        energy_fn = max_energy(energy_fn, energy_in(part_context))
        centre = part_context.centre[0]  # start the chains about the part
    generator = torch.Generator().manual_seed(int(seed))
    X_chunks, energy_chunks = (
        [torch.zeros(0, 4, 4, dtype=torch.float64)],
        [torch.zeros(0, dtype=torch.float64)],
    )
    for size in chunk_sizes(n, chunk):
        X, energy = langevin(
            energy_fn,
            size,
            sampler=config.sampler,
            diffusion=config.diffusion,
            centre=centre,
            generator=generator,
        )
        X_chunks.append(X.cpu().double())
        energy_chunks.append(energy.detach().cpu().double())
        if progress is not None:
            progress(size)
    X = torch.cat(X_chunks)
    # Poses leave in float64 with exact rotations: float32 steps drift by ~1e-7 per step.
    X[:, :3, :3] = nearest_rotation(X[:, :3, :3])
    return X.numpy(), torch.cat(energy_chunks).double().numpy()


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
    """

    cloud: np.ndarray
    name: str
    object_file: str
    object_seed: int
    category: str
    scale: float
    mesh_sha256: str = ""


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
        return GenerationObject(cloud, name, object, object_seed, object, 1.0, digest)
    obj = drake_grasp.load_object(mesh, scale=scale)
    scale_out = 1.0 if scale is None else float(scale)
    cloud = object_cloud(obj, num_points, seed)
    digest = mesh_sha256(obj.mesh)
    return GenerationObject(cloud, Path(mesh).stem, str(mesh), -1, "mesh", scale_out, digest)


def object_cloud(obj, count: int, seed: int) -> np.ndarray:
    """(count, 3) points uniform on a ``GraspObject``'s surface (m, W), seeded."""
    points, _ = trimesh.sample.sample_surface(obj.mesh, count, seed=np.random.default_rng(seed))
    return np.asarray(points, float)


def region_parts(
    target_region, cloud: np.ndarray, *, part_points: int, pairs: bool, n: int
) -> tuple[list[np.ndarray], int]:
    """The target parts of a single-arm generator's ``target_region`` and the samples per part.

    Returns:
        (parts: 0, 1 or 2 (K, 3) point sets in W, samples to draw for each part (or for the whole
        object): n, or 2 n where one set of samples must give n pairs).

    Raises:
        ValueError: two regions without ``pairs``; more than two (``target_regions``).
    """
    regions = target_regions(target_region)
    if len(regions) == 2 and not pairs:
        raise ValueError("two target regions (one per arm) need --pairs")
    for region in regions:
        check_region(region, cloud)
    parts = [region.part(cloud, part_points) for region in regions]
    return parts, n if len(parts) == 2 else (2 * n if pairs else n)


Draw = Callable[[], tuple[list[np.ndarray], list[np.ndarray], int]]
"""A single-arm generator's sampling: () -> (X_WG (M_i, 4, 4) and energies (M_i,) of each
part's kept samples, chains run)."""


def single_arm_result(
    draw: Draw,
    parts: list[np.ndarray],
    *,
    source: GenerationObject,
    gripper,
    n: int,
    pairs: bool,
    regions: int,
    out,
    meta: dict,
) -> GenerationResult:
    """A single-arm generator's result: its samples, the pairs where asked, the file written.

    Args:
        draw: samples the request (``Draw``). parts: the 0, 1 or 2 target parts (stored in
            the file). n: pairs asked (with ``pairs``).
        meta: the generator's ``meta/config``; it gains kept, sampled, regions, the pairing,
            and with ``pairs`` pairs_asked, pairs_made and pairs_short (why fewer, or null).
    """
    X_parts, energy_parts, sampled = draw()
    pair_X = pair_energy = shortfall = None
    if pairs:
        pair_X, pair_energy = pair_singles(
            X_parts, energy_parts, source.cloud, gripper, n, regions=regions
        )
        if len(pair_X) < n:
            kept = sum(len(X) for X in X_parts)
            where = "across the two regions" if len(parts) == 2 else f"among {regions} regions"
            shortfall = (
                f"only {len(pair_X)} of {n} pairs: the {kept} grasps kept of {sampled} sampled "
                f"hold no more pairs {where} whose grippers do not collide (each grasp is used "
                "once); ask for more, or try another --sample-seed"
            )
    X, energy = np.concatenate(X_parts), np.concatenate(energy_parts)
    part = np.concatenate(parts) if parts else None
    result = GenerationResult(
        X, energy, pair_X, pair_energy, source.cloud, part, None, shortfall=shortfall
    )
    if out is not None:
        meta = meta | {
            "kept": len(X),
            "sampled": int(sampled),
            "regions": len(parts),
            "pairs": (None if not pairs else "regions" if len(parts) == 2 else "farthest_regions"),
        }
        if pairs:
            meta |= {"pairs_asked": int(n), "pairs_made": len(pair_X), "pairs_short": shortfall}
        result.path = write_generation(
            out,
            source,
            (gripper.name, gripper.name),
            meta,
            singles=X,
            singles_energy=energy,
            pairs=pair_X,
            pairs_energy=pair_energy,
            target_regions=parts,
        )
    return result


def pair_singles(
    X_parts: list[np.ndarray],
    energy_parts: list[np.ndarray],
    cloud: np.ndarray,
    gripper,
    count: int,
    *,
    regions: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Dual-arm pairs of a single-arm learner's samples (same gripper on both arms).

    Args:
        X_parts: (M_i, 4, 4) X_WG of each target region's samples (two regions: one per arm,
            paired across them by summed energy), or one array (pairs by the farthest-region
            heuristic over ``regions`` regions). energy_parts: their (M_i,) energies.
        cloud: (P, 3) the object cloud, m in W. gripper: the ``GripperSpec``. count: pairs.

    Returns:
        (pairs (N, 2, 4, 4), pair energies (N,)), N <= count.
    """
    X, energy = np.concatenate(X_parts), np.concatenate(energy_parts)
    if len(X_parts) == 2:
        in_left = np.arange(len(X)) < len(X_parts[0])
        return region_pairs(X, energy, in_left, (gripper, gripper), count)
    return farthest_region_pairs(X, energy, cloud, (gripper, gripper), count, regions=regions)


def checkpoint_meta(generator: str, ckpt: Path, state: dict, *, seed: int, n: int) -> dict:
    """The ``meta/config`` fields every generated file has: generator, checkpoint (path,
    sha256, steps), data set hash, seed and n."""
    return {
        "generator": generator,
        "checkpoint": str(ckpt),
        "checkpoint_sha256": file_digest(ckpt),
        "checkpoint_steps": int(state["step"]),
        "dataset_hash": state["dataset_hash"],
        "seed": int(seed),
        "n": int(n),
    }


def write_generation(
    out,
    source: GenerationObject,
    gripper_names: tuple[str, str],
    meta: dict,
    *,
    singles: np.ndarray | None = None,
    singles_energy: np.ndarray | None = None,
    pairs: np.ndarray | None = None,
    pairs_energy: np.ndarray | None = None,
    target_regions: Sequence[np.ndarray] = (),
) -> Path:
    """Writes a generated-grasps file of ``source``'s object and the target regions sampled on.

    ``meta`` gains its "object": source, seed, name, scale and the mesh's sha256 (for the
    evaluator's check; none for a bare cloud).
    """
    meta = meta | {
        "object": {
            "source": source.object_file,
            "object_seed": source.object_seed,
            "name": source.name,
            "scale": float(source.scale),
        }
        | ({"mesh_sha256": source.mesh_sha256} if source.mesh_sha256 else {})
    }
    return write_generated_file(
        out,
        GeneratedGrasps(
            object_file=source.object_file,
            object_seed=source.object_seed,
            scale=source.scale,
            category=source.category,
            gripper_names=gripper_names,
            singles=singles,
            singles_energy=singles_energy,
            pairs=pairs,
            pairs_energy=pairs_energy,
            config=meta,
            target_regions=[np.asarray(region, float) for region in target_regions],
        ),
    )


SHIPPED_CHECKPOINT = Path(__file__).resolve().parent / "checkpoints" / "cgdf_small.pt"
# The ``small`` checkpoint of each learner, where the package ships one.
SHIPPED_CHECKPOINTS = {
    "cgdf": SHIPPED_CHECKPOINT,
    "se3dif": SHIPPED_CHECKPOINT.with_name("se3dif_small.pt"),
    "vcgs": SHIPPED_CHECKPOINT.with_name("vcgs_small.pt"),
    "dagdiff": SHIPPED_CHECKPOINT.with_name("dagdiff_small.pt"),
}


def shipped_checkpoint(learner: str = "cgdf") -> Path:
    """The learner's shipped ``small`` checkpoint.

    Raises:
        FileNotFoundError: the package ships none for this learner (naming the fix).
    """
    if learner not in SHIPPED_CHECKPOINTS:
        raise FileNotFoundError(
            f"the package ships no {learner} checkpoint (only {', '.join(SHIPPED_CHECKPOINTS)}); "
            f"train one with drake-grasp train {learner} and pass it with --ckpt"
        )
    path = SHIPPED_CHECKPOINTS[learner]
    if not path.is_file():
        raise FileNotFoundError(
            f"no shipped {learner} checkpoint ({path} is missing); train one with drake-grasp "
            f"train {learner} and pass it with --ckpt"
        )
    return path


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


def load_generator(
    ckpt: str | os.PathLike | None,
    learner: str,
    *,
    device: str,
    object: str | None,  # noqa: A002 (the command line's --object)
    object_seed: int,
    mesh: str | os.PathLike | None,
    scale: float | None,
    points: np.ndarray | str | os.PathLike | None,
    seed: int,
    out: str | os.PathLike | None = None,
    overwrite: bool = True,
) -> LoadedGenerator:
    """What every ``generate`` starts from: ``learner``'s checkpoint and the object's cloud.

    The object arguments and a ``points`` cloud (``read_cloud``) are checked before the
    checkpoint loads, the output file once it has (a checkpoint of another learner is the
    first thing to say); the cloud has the config's ``data.num_points`` points, drawn with
    ``seed`` (``generation_object``).

    Args:
        ckpt: the checkpoint; None for the learner's shipped ``small`` one.
        learner: the learner the checkpoint must be of.
        device: "cpu", "cuda" or "auto".
        object, object_seed, mesh, scale, points, seed: as ``generation_object``.
        out: the file that will be written (checked writable), or None. overwrite: whether
            an existing ``out`` may be replaced.

    Raises:
        ValueError: not exactly one of object, mesh and points; a cloud that cannot be used;
            a checkpoint of another learner (naming both).
        FileNotFoundError: no checkpoint file (or none shipped for the learner), no cloud file.
        IsADirectoryError, PermissionError, FileExistsError: ``out`` cannot be written.
    """
    check_one_object(object=object, mesh=mesh, points=points)
    cloud = None if points is None else read_cloud(points)
    ckpt = shipped_checkpoint(learner) if ckpt is None else Path(ckpt)
    model, config, state = load_checkpoint(ckpt, device=device, learner=learner)
    check_output(out, overwrite=overwrite)
    if cloud is not None:
        check_cloud_size(cloud, config.data.num_points, label=cloud_label(points))
        points = cloud
    source = generation_object(
        object=object,
        object_seed=object_seed,
        mesh=mesh,
        scale=scale,
        points=points,
        num_points=config.data.num_points,
        seed=seed,
    )
    return LoadedGenerator(ckpt, model, config, state, source)


def generate(
    ckpt: str | os.PathLike | None = None,
    *,
    learner: str = "cgdf",
    n: int,
    out: str | os.PathLike | None = None,
    object: str | None = None,  # noqa: A002 (the command line's --object)
    object_seed: int = 0,
    mesh: str | os.PathLike | None = None,
    scale: float | None = None,
    points: np.ndarray | str | os.PathLike | None = None,
    target_region: TargetRegion | str | Sequence[TargetRegion | str] | None = None,
    region_mode: str = "guided",
    pairs: bool = False,
    seed: int = 0,
    device: str = "cpu",
    grippers: Sequence[str] | None = None,
    chunk: int = DEFAULT_CHUNK,
    progress: bool = False,
    overwrite: bool = True,
) -> GenerationResult:
    """Generates grasps on one object with a CGDF or SE(3)-DiF checkpoint.

    Args:
        ckpt: the checkpoint (``drake-grasp train LEARNER``); None: the learner's ``small``
            checkpoint that ships with the package (``SHIPPED_CHECKPOINTS``, see
            learning/checkpoints/README.md).
        learner: "cgdf" or "se3dif": the learner the checkpoint must be of; the file's
            ``meta/config`` "generator" names it.
        n: grasps to sample (pairs: pairs wanted; 2 n singles are sampled for them).
        out: generated-grasps file to write (``.h5``), or None.
        object: library name, with ``object_seed``; or ``mesh`` (with ``scale``); or
            ``points``, a (P, 3) cloud in m (array or ``.npy``) with no object for the evaluator.
        target_region: sample on this region (``TargetRegion`` or its text), or on each of
            two regions, one per arm (with ``pairs``: n grasps on each region, paired across
            them by summed energy; the singles written are both regions' grasps).
        region_mode: "guided" (part-guided diffusion) or "filter" (the naive alternative of
            the sample-efficiency ablation: sample on the whole object, keep the grasps whose
            centre is within the TG threshold, 6 cm, of a part point).
        pairs: also form dual-arm pairs by the farthest-region heuristic (at most n; the
            result's ``shortfall`` says why where fewer).
        seed: of the cloud draw and the sampler. device: "cpu", "cuda" or "auto".
        grippers: (left, right) asked for; both must be the checkpoint's gripper (None: it).
        chunk: Langevin chains run at once (``DEFAULT_CHUNK``; memory is one chunk's).
        progress: a tqdm bar on stderr, and for n over one chunk the cost said up front.
        overwrite: whether an existing ``out`` may be replaced (the command: ``--overwrite``).

    Raises:
        ValueError: not exactly one of object, mesh and points (naming them); a cloud, a
            gripper or a target region that cannot be used; more than two regions, or two
            without ``pairs``; a checkpoint of another learner.
        FileNotFoundError: no checkpoint file (or none shipped for the learner).
        IsADirectoryError, PermissionError, FileExistsError: ``out`` cannot be written
            (found before any sampling).
    """
    check_learner(learner)
    if region_mode not in ("guided", "filter"):
        raise ValueError(f"region_mode must be 'guided' or 'filter', got {region_mode!r}")
    chunk_sizes(1, chunk)
    ckpt, model, config, state, source = load_generator(
        ckpt,
        learner,
        device=device,
        object=object,
        object_seed=object_seed,
        mesh=mesh,
        scale=scale,
        points=points,
        seed=seed,
        out=out,
        overwrite=overwrite,
    )
    check_grippers(grippers, state["gripper"], ckpt)
    gripper = drake_grasp.load_gripper(state["gripper"])
    cloud = source.cloud
    parts, count = region_parts(
        target_region, cloud, part_points=config.sampler.part_points, pairs=pairs, n=n
    )
    guided = bool(parts) and region_mode == "guided"
    bar = SamplingProgress(count * max(1, len(parts)), chunk=chunk, enabled=progress)

    def draw():
        X_parts, energy_parts = [], []
        # Each region's chains get their own seed so that region B's are not region A's copy.
        for index, part in enumerate(parts or [None]):
            X, energy = sample_grasps(
                model,
                cloud,
                count,
                config=config,
                seed=seed + index,
                part=part if guided else None,
                chunk=chunk,
                progress=bar,
            )
            keep = energy_filter(energy, config.sampler.energy_quantile)
            if part is not None and not guided:
                keep &= on_region(X, part, gripper.tcp_offset, TG_THRESHOLD_M)
            X_parts.append(X[keep])
            energy_parts.append(energy[keep])
        return X_parts, energy_parts, count * len(X_parts)

    meta = checkpoint_meta(learner, ckpt, state, seed=seed, n=n) | {
        "sampler": dict(vars(config.sampler)),
        "diffusion": dict(vars(config.diffusion)),
        "part_guided": guided,
        "region_filter": bool(parts) and not guided,
        "chunk": int(chunk),
    }
    try:
        return single_arm_result(
            draw,
            parts,
            source=source,
            gripper=gripper,
            n=n,
            pairs=pairs,
            regions=config.sampler.regions,
            out=out,
            meta=meta,
        )
    finally:
        bar.close()


def target_regions(target_region) -> list[TargetRegion]:
    """0, 1 or 2 ``TargetRegion`` from None, one region (or its text) or a sequence of them."""
    if target_region is None:
        return []
    if isinstance(target_region, (str, TargetRegion)):
        target_region = [target_region]
    regions = [parse_target_region(r) if isinstance(r, str) else r for r in target_region]
    if len(regions) > 2:
        raise ValueError(f"give one or two target regions (one per arm), got {len(regions)}")
    return regions
