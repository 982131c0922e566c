"""Build jobs: which objects to build, with which configuration, into which files.

A job names one object (a library name with its seed, or a mesh file) and its output file; the
configuration is one ``BuildConfig`` shared by all jobs. Each object's random seed is derived from
the build seed and the job's name only, so an object's file does not depend on which other
objects are built, in which order, or on which worker.

``BuildConfig`` is configuration as data, like Drake's own config structs: one dataclass per
stage (sampling, pairing, labels, scene), loaded from YAML with Drake's ``yaml_load_typed``
(fields left out keep their defaults, unknown fields are an error) and written with
``yaml_dump_typed``::

    config = BuildConfig.from_yaml("build.yaml")          # e.g. "labels: {preset: dg16m}"
    config.to_yaml("build.yaml")
    config = BuildConfig.from_data_file("data/chair_s0.h5")  # the config a file was built with

Each data set file stores ``config.to_dict()`` as the ``build`` entry of its ``meta/config``,
and that entry loads back into an equal ``BuildConfig``.
"""

# No `from __future__ import annotations`: Drake's yaml_load_typed reads BuildConfig's field
# types at run time.
import os
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from pydrake.common.yaml import yaml_dump, yaml_dump_typed, yaml_load, yaml_load_typed

from drake_grasp.files import write_text_atomic
from drake_grasp.pairing import PairingConfig
from drake_grasp.pipeline.labelling import LabelConfig
from drake_grasp.sampling import SamplingConfig
from drake_grasp.scene import SceneConfig

MESH_SUFFIXES = (".obj", ".stl", ".ply", ".off", ".glb", ".gltf", ".dae")

# The first bytes of every HDF5 file (a data set file given where a config is expected).
HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"

# DG16M's approach check: no collision anywhere on the last 5 cm of the approach (m).
APPROACH_SWEEP = 0.05


def default_build_scene_config() -> SceneConfig:
    """The scene of a build: ``SceneConfig`` with DG16M's 0.05 m approach sweep."""
    return SceneConfig(approach_sweep=APPROACH_SWEEP)


@dataclass(eq=False)
class BuildConfig:
    """Configuration of a data set build (stored in each file's ``meta/config``).

    Attributes:
        grippers: [left, right] gripper names (``drake-grasp grippers list``); equal names
            build one set of singles shared by both arms.
        sampling: single-arm sampling parameters (``SamplingConfig``: ``num_grasps`` single
            grasps per gripper, DG16M's 500, ...).
        pairing: pairing parameters (``PairingConfig``: ``min_distance`` m, ...).
        labels: labelling parameters (``LabelConfig``: ``preset``, ``max_passing``,
            ``residuals``, ...).
        scene: the Drake scene of the contact queries (``SceneConfig``); its
            ``approach_sweep`` (m, default 0.05) is the approach length that sampling checks for
            collisions, the one place that setting lives.
        point_cloud_points: surface points stored per object (for the loader).
        seed: build seed; each object's seed derives from it and the object's name.

    Two configs are equal when their YAML is (Drake's config structs, such as the scene's
    plant, have no value equality of their own).
    """

    grippers: list[str] = field(default_factory=lambda: ["panda_hand", "panda_hand"])
    sampling: SamplingConfig = field(default_factory=SamplingConfig)
    pairing: PairingConfig = field(default_factory=PairingConfig)
    labels: LabelConfig = field(default_factory=LabelConfig)
    scene: SceneConfig = field(default_factory=default_build_scene_config)
    point_cloud_points: int = 2048
    seed: int = 0

    def __post_init__(self) -> None:
        self.grippers = [str(name) for name in self.grippers]
        self.check()

    def check(self) -> None:
        """Raises ValueError naming the field that is out of range (also after a YAML load).

        Raises:
            ValueError: a field is out of range.
        """
        if len(self.grippers) != 2:
            raise ValueError(
                f"BuildConfig.grippers must be [left, right] gripper names, got {self.grippers}"
            )
        if self.sampling.num_grasps < 2:
            raise ValueError(
                f"BuildConfig.sampling.num_grasps must be at least 2, got "
                f"{self.sampling.num_grasps}"
            )
        if not self.scene.approach_sweep > 0.0:
            raise ValueError(
                f"BuildConfig.scene.approach_sweep must be positive (m; DG16M: "
                f"{APPROACH_SWEEP}), got {self.scene.approach_sweep}"
            )
        if self.point_cloud_points < 0:
            raise ValueError(
                f"BuildConfig.point_cloud_points must be >= 0, got {self.point_cloud_points}"
            )
        self.labels.check()

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, BuildConfig):
            return NotImplemented
        return self.to_dict() == other.to_dict()

    def __reduce__(self):
        # Drake's config structs (the scene's plant) do not pickle: a worker process receives
        # the YAML text, which holds every field exactly (floats at full precision).
        return (_from_yaml_text, (self.to_yaml(),))

    def to_dict(self) -> dict[str, Any]:
        """A JSON-serialisable view: the YAML document as plain dicts, lists and numbers."""
        return yaml_load(data=self.to_yaml())

    def to_yaml(self, path: str | os.PathLike | None = None) -> str:
        """The config as YAML (Drake's ``yaml_dump_typed``); written atomically to ``path``.

        Args:
            path: optional file to write.

        Returns:
            The YAML text.
        """
        text = yaml_dump_typed(self)
        if path is not None:
            write_text_atomic(path, text)
        return text

    @staticmethod
    def from_yaml(path: str | os.PathLike) -> "BuildConfig":
        """Loads a config from a YAML (or JSON) file; fields not given keep their defaults.

        The file holds a ``BuildConfig`` (as ``to_yaml`` writes it), or a data set file's
        ``meta/config`` (its ``build`` entry is loaded); a data set file itself (HDF5) is read
        with :meth:`from_data_file`.

        Raises:
            FileNotFoundError: no such file.
            ValueError: naming the file and the field that is unknown or malformed.
        """
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"build config {str(path)!r} is not a file")
        with open(path, "rb") as handle:
            if handle.read(len(HDF5_SIGNATURE)) == HDF5_SIGNATURE:
                return BuildConfig.from_data_file(path)
        try:
            text = path.read_text(encoding="utf-8")
        except UnicodeDecodeError:
            raise ValueError(
                f"build config {str(path)!r} is neither YAML text nor a data set file"
            ) from None
        return _from_yaml_text(text, source=str(path))

    @staticmethod
    def from_dict(data: dict[str, Any], *, source: str = "dict") -> "BuildConfig":
        """The config of a plain dict (``to_dict``'s output, a ``meta/config`` ``build`` entry).

        Raises:
            ValueError: naming ``source`` and the field that is unknown or malformed.
        """
        if not isinstance(data, dict):
            raise ValueError(f"{source}: a build config must be a mapping, got {type(data)}")
        return _from_yaml_text(yaml_dump(data), source=source)

    @staticmethod
    def from_data_file(path: str | os.PathLike) -> "BuildConfig":
        """The config a drake-grasp data set file was built with (its ``meta/config``).

        Raises:
            ValueError: the file holds no drake-grasp build configuration.
        """
        from drake_grasp.dataset.readers import read_grasp_file

        config = read_grasp_file(path).config
        if not isinstance(config, dict) or not isinstance(config.get("build"), dict):
            raise ValueError(
                f"{str(path)!r} holds no drake-grasp build configuration (meta/config has no "
                "'build' entry); pass a file written by 'drake-grasp build'"
            )
        return BuildConfig.from_dict(config["build"], source=f"{path} meta/config")


def _from_yaml_text(text: str, *, source: str = "YAML") -> BuildConfig:
    """Loads YAML text (a BuildConfig, or a ``meta/config`` with a ``build`` entry)."""
    try:
        document = yaml_load(data=text)
    except yaml.YAMLError as error:
        raise ValueError(f"{source}: not YAML: {error}") from None
    if document is None:
        document = {}
    if not isinstance(document, dict):
        raise ValueError(f"{source}: a build config must be a mapping, got {type(document)}")
    # BuildConfig has no "build" field, so a root with one is a data set file's meta/config.
    child = "build" if "build" in document else None
    try:
        config = yaml_load_typed(schema=BuildConfig, data=text or "{}", child_name=child)
    except (AssertionError, AttributeError, RuntimeError, TypeError, ValueError) as error:
        # Drake names an unknown or mistyped field; a section given as a scalar fails deeper.
        raise ValueError(
            f"{source}: not a BuildConfig ({type(error).__name__}: {error}); see the fields of "
            "drake_grasp.pipeline.BuildConfig and its sections"
        ) from None
    try:
        config.__post_init__()  # normalise and check, as the constructor does
    except ValueError as error:
        raise ValueError(f"{source}: {error}") from None
    return config


@dataclass(frozen=True)
class ObjectJob:
    """One object to build.

    Attributes:
        name: output stem, e.g. ``bucket_s0`` or a mesh file's stem.
        source: library name or mesh path.
        object_seed: seed of a library object's dimensions (ignored for meshes).
        out_path: final HDF5 file.
        scale: uniform mesh scale (-, e.g. 0.001 for a file in mm), or None: the loader's.
        mass: object mass (kg), or None: the object's own.
        friction: Coulomb friction coefficient (-), or None: the object's own.
    """

    name: str
    source: str
    object_seed: int
    out_path: Path
    scale: float | None = None
    mass: float | None = None
    friction: float | None = None

    def derived_seed(self, build_seed: int) -> int:
        """The object's own seed: a function of the build seed and the job name only."""
        return (int(build_seed) * 1_000_003 + zlib.crc32(self.name.encode())) % (2**31)

    def overrides(self) -> dict[str, float]:
        """The ``load_object`` keywords this job sets (scale=, mass=, friction=; None left out)."""
        values = {"scale": self.scale, "mass": self.mass, "friction": self.friction}
        return {k: float(v) for k, v in values.items() if v is not None}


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
