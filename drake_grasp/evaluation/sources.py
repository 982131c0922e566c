"""What an evaluation needs from a grasp file: the poses, the object and the grippers.

Any layout that ``drake_grasp.dataset.read_grasp_file`` reads is accepted. The object is
reloaded as follows:

* our files (``format = "drake_grasp"``): the build's ``meta/config`` names the source; a
  library name is rebuilt with its dimension seed (the same object, bit for bit), a mesh path is
  reloaded with the file's mass and friction;
* generated-grasps files (``drake_grasp.dataset.generated``): a library object as our files
  (``meta/config``'s object and seed), a mesh (``object/category = "mesh"``) as below;
* DG16M, DA2 and ACRONYM files: ``object/file`` is a mesh path, looked up as given, relative to
  the grasp file's folder and relative to the working directory, then scaled by
  ``object/scale``; ``mesh=`` gives the mesh instead (the file's scale is still applied). Their
  ``object/mass`` is used where stored (DA2 stores none: the default density's mass).

Grippers: our file's ``gripper/names``; the Robotiq 2F-85 for DG16M and DA2 (the gripper their
grasps were made for); the Franka hand for ACRONYM. The stability preset: our file's build
preset; "dg16m" for DG16M and DA2 files; "physical" otherwise.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from drake_grasp.dataset import GraspDataset, read_grasp_file
from drake_grasp.objects import load_object

# Gripper of each published layout's grasps.
DEFAULT_GRIPPERS = {
    "dg16m": ("robotiq_2f85", "robotiq_2f85"),
    "da2": ("robotiq_2f85", "robotiq_2f85"),
    "acronym": ("panda_hand", "panda_hand"),
}
DEFAULT_PRESETS = {"dg16m": "dg16m", "da2": "dg16m"}


@dataclass
class EvaluationSource:
    """One grasp file, ready to evaluate.

    Attributes:
        data: the file's contents (poses X_WG (N, 2, 4, 4), or (N, 4, 4) for ACRONYM).
        obj: the object (``GraspObject``), mesh in W.
        gripper_names: (left, right) gripper models.
        preset: the force-closure preset the file's layout implies.
        object_source: where the object came from (library name and seed, or mesh path).
    """

    data: GraspDataset
    obj: object
    gripper_names: tuple[str, str]
    preset: str
    object_source: str

    @property
    def name(self) -> str:
        """The row name: our build's object name (e.g. "bar_s0"), else the object's name."""
        built = self.data.config.get("object", {}).get("name")
        return str(built or getattr(self.obj, "name", "") or self.data.path.stem)


def load_source(
    path: str | os.PathLike,
    *,
    mesh: str | os.PathLike | None = None,
    grippers: tuple[str, str] | None = None,
    mesh_overrides: dict[str, float] | None = None,
) -> EvaluationSource:
    """Reads a grasp file and reloads its object.

    Args:
        path: the grasp file (ours, DG16M, DA2 or ACRONYM).
        mesh: the object's mesh file, for files whose ``object/file`` is not available here.
        grippers: (left, right) gripper models overriding the file's.
        mesh_overrides: with ``mesh``, ``load_object`` keywords (scale=, mass=, friction=)
            overriding the file's values.

    Returns:
        The file, its object, grippers and default preset.

    Raises:
        FileNotFoundError: no such grasp file, or its object mesh cannot be found (naming both
            and the fix).
        ValueError: the file is not a grasp file (naming it).
    """
    data = read_grasp_file(path)
    extras = _read_extras(data.path)
    if mesh is not None:
        obj = _load_mesh(Path(mesh), data, extras["friction"], overrides=mesh_overrides)
        source = str(mesh)
    elif data.format == "drake_grasp" or (data.format == "generated" and data.category != "mesh"):
        obj, source = _load_ours(data, extras["friction"])
    else:
        obj, source = _load_mesh(_find_mesh(data), data, extras["friction"]), data.object_file
    if grippers is None:
        grippers = extras["gripper_names"] or DEFAULT_GRIPPERS.get(
            data.format, ("panda_hand", "panda_hand")
        )
    preset = DEFAULT_PRESETS.get(data.format, "physical")
    if data.format == "drake_grasp":
        preset = str(data.config.get("build", {}).get("labels", {}).get("preset", "physical"))
    return EvaluationSource(data, obj, tuple(grippers), preset, source)


def _read_extras(path: Path) -> dict:
    """``gripper/names`` and ``object/friction``, which GraspDataset does not carry."""
    out: dict = {"gripper_names": None, "friction": None}
    with h5py.File(path, "r") as f:
        if "gripper/names" in f:
            names = [n.decode() if isinstance(n, bytes) else str(n) for n in f["gripper/names"][()]]
            if len(names) == 2:
                out["gripper_names"] = (names[0], names[1])
        if "object/friction" in f:
            friction = float(np.asarray(f["object/friction"][()]).reshape(-1)[0])
            out["friction"] = friction if np.isfinite(friction) and friction > 0 else None
    return out


def _load_ours(data: GraspDataset, friction: float | None):
    """Our file's object: the library object rebuilt from its seed, or its mesh reloaded."""
    info = data.config.get("object", {})
    source = str(info.get("source", data.object_file))
    if not source:
        raise ValueError(f"'{data.path}' names no object (object/file is empty); pass --mesh")
    candidate = _resolve(source, data.path)
    if candidate is not None:
        # The build's --scale, if it gave one (meta/config object.scale), else the file's own.
        return _load_mesh(candidate, data, friction, scale=info.get("scale")), source
    if Path(source).suffix or os.sep in source:
        raise FileNotFoundError(_missing_mesh_message(data, [source]))
    seed = int(info.get("object_seed", 0))
    return load_object(source, seed=seed), f"{source} (seed {seed})"


def _find_mesh(data: GraspDataset) -> Path:
    if not data.object_file:
        raise FileNotFoundError(
            f"'{data.path}' stores no object/file; pass --mesh PATH with the object's mesh"
        )
    found = _resolve(data.object_file, data.path)
    if found is None:
        raise FileNotFoundError(
            _missing_mesh_message(data, _candidates(data.object_file, data.path))
        )
    return found


def _candidates(name: str, grasp_file: Path) -> list[str]:
    path = Path(name)
    if path.is_absolute():
        return [str(path)]
    return [str(grasp_file.parent / path), str(Path.cwd() / path)]


def _resolve(name: str, grasp_file: Path) -> Path | None:
    for candidate in _candidates(name, grasp_file):
        if Path(candidate).is_file():
            return Path(candidate)
    return None


def _missing_mesh_message(data: GraspDataset, looked: list[str]) -> str:
    return (
        f"'{data.path}': object mesh '{data.object_file}' not found (looked for "
        f"{', '.join(repr(p) for p in looked)}); pass --mesh PATH with the object's mesh"
    )


def _load_mesh(
    mesh: Path, data: GraspDataset, friction: float | None, *, scale="file", overrides=None
):
    if not mesh.is_file():
        raise FileNotFoundError(f"mesh '{mesh}' given for '{data.path}' does not exist")
    if scale == "file":
        scale = data.scale if np.isfinite(data.scale) and data.scale > 0 else None
    mass = data.mass if np.isfinite(data.mass) and data.mass > 0 else None
    return load_object(
        mesh, **({"mass": mass, "friction": friction, "scale": scale} | (overrides or {}))
    )
