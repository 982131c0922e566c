"""Build jobs: which objects to build, with which configuration, into which files.

A job names one object (a library name with its seed, or a mesh file) and its output file; the
configuration is one ``BuildConfig`` shared by all jobs. Each object's random seed is derived from
the build seed and the job's name only, so an object's file does not depend on which other
objects are built, in which order, or on which worker.
"""

from __future__ import annotations

import dataclasses
import json
import zlib
from dataclasses import dataclass, field
from pathlib import Path

from drake_grasp.pairing import PairingConfig
from drake_grasp.pipeline.labelling import LabelConfig
from drake_grasp.sampling import SamplingConfig

MESH_SUFFIXES = (".obj", ".stl", ".ply", ".off", ".glb", ".gltf", ".dae")


@dataclass(frozen=True)
class BuildConfig:
    """Configuration of a data set build (stored in each file's ``meta/config``).

    Attributes:
        grippers: (left, right) gripper names; equal names build one set of singles.
        sampling: single-arm sampling parameters.
        pairing: pairing parameters.
        labels: labelling parameters.
        point_cloud_points: surface points stored per object (for the loader).
        seed: build seed.
    """

    grippers: tuple[str, str] = ("panda_hand", "panda_hand")
    sampling: SamplingConfig = field(default_factory=SamplingConfig)
    pairing: PairingConfig = field(default_factory=PairingConfig)
    labels: LabelConfig = field(default_factory=LabelConfig)
    point_cloud_points: int = 2048
    seed: int = 0

    def to_dict(self) -> dict:
        """A JSON-serialisable view (tuples as lists)."""
        return json.loads(json.dumps(dataclasses.asdict(self)))


@dataclass(frozen=True)
class ObjectJob:
    """One object to build.

    Attributes:
        name: output stem, e.g. ``bucket_s0`` or a mesh file's stem.
        source: library name or mesh path.
        object_seed: seed of a library object's dimensions (ignored for meshes).
        out_path: final HDF5 file.
    """

    name: str
    source: str
    object_seed: int
    out_path: Path

    def derived_seed(self, build_seed: int) -> int:
        """The object's own seed: a function of the build seed and the job name only."""
        return (int(build_seed) * 1_000_003 + zlib.crc32(self.name.encode())) % (2**31)


def library_jobs(names: list[str], object_seeds: list[int], out_dir: Path) -> list[ObjectJob]:
    """Jobs for library objects: every name with every seed, files ``<name>_s<seed>.h5``."""
    return [
        ObjectJob(f"{name}_s{seed}", name, int(seed), Path(out_dir) / f"{name}_s{seed}.h5")
        for name in names
        for seed in object_seeds
    ]


def mesh_jobs(mesh_dir: Path, out_dir: Path) -> list[ObjectJob]:
    """Jobs for every mesh file in ``mesh_dir`` (sorted by name), files ``<stem>.h5``.

    Raises:
        FileNotFoundError: ``mesh_dir`` is not a folder.
    """
    mesh_dir = Path(mesh_dir)
    if not mesh_dir.is_dir():
        raise FileNotFoundError(f"--meshes {str(mesh_dir)!r} is not a folder")
    files = sorted(p for p in mesh_dir.iterdir() if p.suffix.lower() in MESH_SUFFIXES)
    return [ObjectJob(p.stem, str(p), 0, Path(out_dir) / f"{p.stem}.h5") for p in files]
