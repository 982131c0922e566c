"""Generation checked by Drake: keep the samples the evaluator's own query passes (issue 25).

A learner's raw samples mostly put a gripper into the object (shipped ``small`` models: GCR
77-86 % on held-out objects). Where the object's mesh is known, ``generate`` oversamples and keeps
the samples that the scene's exact query calls closing and collision-free, in rounds, until n
are kept or ``MAX_FACTOR`` times the raw path's samples have been drawn (the shortfall is then
said, never silent).

The check is the evaluator's, not a second implementation: the scene is built as
``drake_grasp.evaluation.evaluate_file`` builds it (``GraspScene(obj, grippers)``, default
config), a pose that is not a rigid transform fails (``rigid_pose_mask``, never handed to the
scene), and a pair passes what FCE asks before its force-closure program: both grippers close on
the object, neither intersects it, and they do not intersect each other
(``Contacts.graspable``, the complement of FCE's ``empty_grasp``, ``object_collision`` and
``gripper_collision``). A single grasp passes what the fit gate and GCR ask of it
(``GraspScene.single_contacts``: found and not ``object_collision``), and its contacts are bit
for bit those of any pair holding it.

Before the check, each sample is centred on its contacts (``GraspScene.centred``): every gripper
that closes on the object is moved along its closing axis until its two contacts lie equally far
either side of its pads' mid-plane, and is then checked where it ends. The coupled fingers close
symmetrically, so an off-centre gripper touches with one finger first and pushes the object by
its offset while the other closes: the checked contacts are not where the object ends up, and
the lift often ends as ``empty_grasp``. Measured on the
shipped DAGDiff's checked pairs, 20 per object, before this step (``benchmarks/RESULTS.md``,
2026-12-24, "Centring"): 69 of the 108 lift failures on the 12 held-out instances were empty
grasps, contacts up to 29 mm off the mid-plane (tray: 18 of 20; all 20 held once centred).
A kept sample's contacts must also lie ``TIP_MARGIN`` inside its pads' fingertip edge, where the
evaluator's query accepts any contact between the pads. The learners' raw samples (``--raw``)
are written as sampled.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field

import numpy as np

from drake_grasp.evaluation.metrics import rigid_pose_mask
from drake_grasp.grippers import GripperSpec
from drake_grasp.scene import Contacts, GraspScene
from learning.generation.chunks import derived_seed

START_FACTOR = 4.0
"""The first round draws this many times the raw path's samples.

Measured (``benchmarks/RESULTS.md``, "Checked generation"): the shipped CGDF's singles pass at
about 28 % (the fit gate's 120 objects), so n pairs from 2 n singles' worth of draws need about
3.6x; the shipped DAGDiff's pairs pass at 2.9 % (bucket) to 21.5 % (bar), so it needs a second
round, sized from the first round's pass rate.
"""

MAX_FACTOR = 16.0
"""The rounds stop at this many times the raw path's samples, kept or not (the cost's bound:
16x the raw time plus the check's ~4 ms per pose)."""

TIP_MARGIN = 1.5e-3
"""m: a kept sample's contacts lie at least this far inside its pads' fingertip edge.

Chosen on training objects (``analysis/checked_centring/``): of the shipped DAGDiff's 204
centred checked pairs on the 12 categories' seed-0 instances, the 16 with a contact in the last
1.5 mm of a pad held 3 of their lifts (10 ended ``empty_grasp``: the object slips off the
fingertips as the fingers close), the other 188 held 155 (82.4 %, against 77.5 % of all 204);
at 2 mm the pairs cut hold more often (13 of 33) than the kept ones fail. The antipodal sampler
puts the fingertip centre, 9 mm from the tip, at its contacts; a learner's samples reach the
edge."""

ROUND_MARGIN = 1.25
"""A later round draws this much more than the pass rate so far says is missing, so that one
more round usually finishes."""


@dataclass
class CheckCounts:
    """How many samples the check saw and passed, for the file's ``meta/config``.

    Attributes:
        unit: "grasp" (singles) or "pair". sampled: samples checked. valid: rigid transforms.
        closing: valid samples whose gripper(s) close on the object (``Contacts.found``).
        object_clear: valid samples whose open gripper(s) miss the object.
        inside_tips: closing samples whose contacts lie ``DrakeCheck.tip_margin`` or more
            inside their pads' fingertip edges.
        grippers_clear: pairs whose two grippers miss each other (None for singles).
        passed: samples passing every check.
    """

    unit: str
    sampled: int = 0
    valid: int = 0
    closing: int = 0
    object_clear: int = 0
    inside_tips: int = 0
    grippers_clear: int | None = None
    passed: int = 0

    def add(self, valid, closing, object_clear, inside_tips, passed, grippers_clear=None) -> None:
        self.sampled += len(valid)
        self.valid += int(np.sum(valid))
        self.closing += int(np.sum(closing))
        self.object_clear += int(np.sum(object_clear))
        self.inside_tips += int(np.sum(inside_tips))
        self.passed += int(np.sum(passed))
        if grippers_clear is not None:
            self.grippers_clear = (self.grippers_clear or 0) + int(np.sum(grippers_clear))

    def to_dict(self) -> dict:
        return {k: v for k, v in vars(self).items() if v is not None}


@dataclass
class DrakeCheck:
    """The evaluator's closing and collision-free query on one object, built once.

    Attributes:
        scene: ``GraspScene(obj, grippers)`` as the evaluator builds it.
        tip_margin: m, how far inside its pads' fingertip edges a passing sample's contacts
            must lie (0: the evaluator's query alone; ``generate`` asks ``TIP_MARGIN``).
        singles_counts, pairs_counts: what ``singles`` and ``pairs`` have seen so far.
    """

    scene: GraspScene
    tip_margin: float = 0.0
    singles_counts: CheckCounts = field(default_factory=lambda: CheckCounts("grasp"))
    pairs_counts: CheckCounts = field(default_factory=lambda: CheckCounts("pair"))

    @classmethod
    def of(cls, obj, grippers, *, tip_margin: float = 0.0) -> DrakeCheck:
        """The check of a ``GraspObject`` with (left, right) grippers (specs or names)."""
        return cls(GraspScene(obj, tuple(grippers)), tip_margin)

    def _inside_tips(self, contacts: Contacts, X_WG: np.ndarray, arm: int) -> np.ndarray:
        """(N,) whether both contacts of gripper ``arm`` at its poses X_WG (N, 4, 4) lie
        ``tip_margin`` or more inside its pads' fingertip edge (False where not found)."""
        points = contacts.points[:, 2 * arm : 2 * arm + 2]
        depth = tip_depths(self.scene.grippers[arm], X_WG, points)
        with np.errstate(invalid="ignore"):
            return np.all(depth >= self.tip_margin, axis=1)

    def centred_singles(self, X_WG: np.ndarray, *, arm: int = 0) -> np.ndarray:
        """Single grasps X_WG (M, 4, 4) of gripper ``arm`` moved along their closing axes onto
        the midpoint of their contacts (``GraspScene.centred_singles``); a pose that is not a
        rigid transform, or that closes on nothing, is returned as it is."""
        X_WG = np.asarray(X_WG, float).reshape(-1, 4, 4).copy()
        valid = rigid_pose_mask(X_WG)
        if valid.any():
            X_WG[valid] = self.scene.centred_singles(X_WG[valid], arm=arm)
        return X_WG

    def centred_pairs(self, X_WG: np.ndarray) -> np.ndarray:
        """``centred_singles`` for pairs X_WG (N, 2, 4, 4) (``GraspScene.centred``)."""
        X_WG = np.asarray(X_WG, float).reshape(-1, 2, 4, 4).copy()
        valid = rigid_pose_mask(X_WG)
        if valid.any():
            X_WG[valid] = self.scene.centred(X_WG[valid])
        return X_WG

    def singles(self, X_WG: np.ndarray, *, arm: int = 0) -> np.ndarray:
        """(M,) bool: single grasps X_WG (M, 4, 4) of gripper ``arm`` that close on the
        object with their open gripper clear of it and their contacts ``tip_margin`` inside
        the fingertips (counted in ``singles_counts``)."""
        X_WG = np.asarray(X_WG, float).reshape(-1, 4, 4)
        valid = rigid_pose_mask(X_WG)
        closing, clear = np.zeros(len(X_WG), bool), np.zeros(len(X_WG), bool)
        inside = np.zeros(len(X_WG), bool)
        if valid.any():
            contacts = self.scene.single_contacts(X_WG[valid], arm=arm)
            closing[valid] = contacts.found[:, arm]
            clear[valid] = ~contacts.object_collision[:, arm]
            inside[valid] = self._inside_tips(contacts, X_WG[valid], arm)
        passed = closing & clear & inside
        self.singles_counts.add(valid, closing, clear, inside, passed)
        return passed

    def pairs(self, X_WG: np.ndarray) -> np.ndarray:
        """(N,) bool: pairs X_WG (N, 2, 4, 4) that FCE would hand to its force-closure program
        (``Contacts.graspable``) with their contacts ``tip_margin`` inside the fingertips
        (counted in ``pairs_counts``)."""
        X_WG = np.asarray(X_WG, float).reshape(-1, 2, 4, 4)
        n = len(X_WG)
        valid = rigid_pose_mask(X_WG)
        closing, clear = np.zeros(n, bool), np.zeros(n, bool)
        apart, passed = np.zeros(n, bool), np.zeros(n, bool)
        inside = np.zeros(n, bool)
        if valid.any():
            contacts = self.scene.contacts(X_WG[valid])
            closing[valid] = contacts.found.all(axis=1)
            clear[valid] = ~contacts.object_collision.any(axis=1)
            apart[valid] = ~contacts.gripper_collision
            inside[valid] = self._inside_tips(contacts, X_WG[valid, 0], 0) & self._inside_tips(
                contacts, X_WG[valid, 1], 1
            )
            passed[valid] = contacts.graspable & inside[valid]
        self.pairs_counts.add(valid, closing, clear, inside, passed, apart)
        return passed


def tip_depths(gripper: GripperSpec, X_WG: np.ndarray, p_WC: np.ndarray) -> np.ndarray:
    """(N, 2) m: how far each of a gripper's two contacts p_WC (N, 2, 3) lies inside its pads'
    fingertip edge along the approach axis z_G, at its poses X_WG (N, 4, 4); NaN where a contact
    is NaN (the gripper closes on nothing). The pads end at the closing region's far face."""
    z_tip = gripper.closing_region_center_G[2] + 0.5 * gripper.closing_region_size[2]
    p_GC_W = p_WC - X_WG[:, None, :3, 3]
    return z_tip - np.einsum("nki,ni->nk", p_GC_W, X_WG[:, :3, 2])


def next_round(base: int, n: int, sampled: int, kept: int, first: int = 0) -> int:
    """Samples to draw in the next round (0: n are kept, or the cap is reached).

    Args:
        base: samples the raw path draws for the request (the factors' unit).
        n: outputs wanted. sampled: samples drawn so far. kept: outputs they give.
        first: the first round draws at least this many (and the cap is at least this): a
            pool for a ranking to choose from, whatever n (DAGDiff's
            ``sampler.checked_chains``).
    """
    left = max(math.floor(MAX_FACTOR * base), first) - sampled
    if kept >= n or left <= 0:
        return 0
    if sampled == 0:
        size = max(math.ceil(START_FACTOR * base), first)
    elif kept == 0:
        size = sampled  # nothing passed yet: double
    else:
        size = math.ceil(ROUND_MARGIN * (n - kept) * sampled / kept)
    return max(1, min(size, left))


def round_seed(seed: int, index: int) -> int:
    """The sampler seed of round ``index`` (round 0: the request's own)."""
    return int(seed) if index == 0 else derived_seed(seed, 1, index)


def check_settings(tip_margin: float = TIP_MARGIN) -> dict:
    """What decides which samples a checked run keeps, as ``meta/config``'s "check" records it:
    a file whose record differs was written by another check (``learning.held_out.generated_by``
    samples it again)."""
    return {
        "query": "drake_grasp.scene.GraspScene.contacts (the evaluator's)",
        "centred": "drake_grasp.scene.GraspScene.centred (each gripper on its contacts)",
        "tip_margin": tip_margin,
        "start_factor": START_FACTOR,
        "max_factor": MAX_FACTOR,
    }


def check_meta(check: DrakeCheck, *, base: int, sampled: int, rounds: int, ranked_by: str) -> dict:
    """``meta/config``'s fields of a checked run: checked, the counts, the factor and rounds.

    Args:
        base: samples the raw path draws (the factor's unit). sampled: samples drawn.
        rounds: rounds run. ranked_by: what ordered the kept ones ("energy", "fc_head").
    """
    counts = {
        c.unit + "s": c.to_dict() for c in (check.singles_counts, check.pairs_counts) if c.sampled
    }
    return {
        "checked": True,
        "check": check_settings(check.tip_margin)
        | {
            "counts": counts,
            "factor": sampled / base if base else 0.0,
            "rounds": int(rounds),
            "ranked_by": ranked_by,
        },
    }


def unchecked_meta(note: str | None) -> dict:
    """``meta/config``'s fields of a run that checked nothing (raw, or a bare cloud: ``note``)."""
    return {"checked": False} | ({} if note is None else {"check_note": note})


NOT_CHECKED = (
    "nothing was checked: --points gives no mesh for Drake's query; the raw samples are "
    "written (give --object or --mesh to check them)"
)
"""What a ``--points`` run says on stderr and stores as ``meta/config``'s check_note."""


def say_round(enabled: bool, rounds: int, kept: int, n: int, unit: str, sampled: int) -> None:
    """One stderr line after a checked round (with the progress output)."""
    if enabled:
        print(
            f"generate: checked by Drake, round {rounds}: {kept} of {n} {unit}s kept after "
            f"{sampled} samples",
            file=sys.stderr,
        )


def shortfall_line(kept: int, n: int, unit: str, sampled: int, base: int) -> str:
    """Why a checked run wrote fewer than n (the cap was reached)."""
    return (
        f"only {kept} of {n} {unit}s passed Drake's closing and collision-free check after "
        f"{sampled} samples ({sampled / base:.1f}x the raw path's {base}, the cap is "
        f"{MAX_FACTOR:g}x); ask for fewer, try another --sample-seed, or pass --raw"
    )


def drake_check(raw: bool, source, grippers) -> tuple[DrakeCheck | None, str | None]:
    """The check of a generation request, or None, with the note to say where nothing is.

    Args:
        raw: the request's ``raw`` (no check asked). source: its ``GenerationObject``.
        grippers: (left, right) specs or names.

    Returns:
        (the check, None) where the mesh is known; (None, ``NOT_CHECKED``) for a bare cloud;
        (None, None) for a raw request.
    """
    if raw:
        return None, None
    if source.obj is None:
        return None, NOT_CHECKED
    return DrakeCheck.of(source.obj, grippers, tip_margin=TIP_MARGIN), None
