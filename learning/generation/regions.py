"""Target regions: parsed from the command line, the cloud points they hold, the TG rule.

A region is given as "x,y,z" (the nearest ``part_points`` cloud points), "x,y,z,r" (a ball),
"box:x0,y0,z0,x1,y1,z1" or a file of (K, 3) points, in metres in the object's frame W
(``parse_target_region``); part guidance and VCGS's mask sample on its points
(``TargetRegion.part``), and a grasp is on it when its centre lies within the TG threshold of a
region point (``on_region``, the evaluator's rule).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np


@dataclass(frozen=True)
class TargetRegion:
    """A target region in W (m): points, a box (low, high), or a centre with a radius.

    A centre without a radius takes the ``SamplerConfig.part_points`` cloud points nearest to
    it (the released script's part: 100 nearest points of a seed point).
    """

    points: np.ndarray | None = None
    low: np.ndarray | None = None
    high: np.ndarray | None = None
    centre: np.ndarray | None = None
    radius: float | None = None

    def part(self, cloud: np.ndarray, part_points: int) -> np.ndarray:
        """(K, 3) the part's points: the given points, or the cloud's points in the region.

        Raises:
            ValueError: the region holds no cloud point (naming it).
        """
        cloud = np.asarray(cloud, float)
        if self.points is not None:
            part = np.asarray(self.points, float).reshape(-1, 3)
        elif self.low is not None:
            inside = np.all((cloud >= self.low) & (cloud <= self.high), axis=1)
            part = cloud[inside]
        elif self.radius is not None:
            part = cloud[np.linalg.norm(cloud - self.centre, axis=1) <= self.radius]
        else:
            order = np.argsort(np.linalg.norm(cloud - self.centre, axis=1), kind="stable")
            part = cloud[order[:part_points]]
        if len(part) == 0:
            raise ValueError(f"target region {self} holds no point of the object's cloud")
        return part


def parse_target_region(text: str) -> TargetRegion:
    """A region from the command line.

    Forms: "x,y,z" (the nearest part_points cloud points), "x,y,z,r" (a ball of radius r),
    "box:x0,y0,z0,x1,y1,z1" (an axis-aligned box), or a ``.npy``/text file of (K, 3) points; all
    in metres, in the object's frame W.

    Raises:
        ValueError: naming the text and the forms.
    """
    forms = "'x,y,z', 'x,y,z,r', 'box:x0,y0,z0,x1,y1,z1' or a file of (K, 3) points"
    if Path(text).is_file():
        from drake_grasp.evaluation import parse_region_points

        return TargetRegion(points=parse_region_points(text))
    body = text[4:] if text.startswith("box:") else text
    try:
        values = np.array([float(v) for v in body.split(",")], float)
    except ValueError as error:
        raise ValueError(f"target region {text!r}: expected {forms}") from error
    if text.startswith("box:") and len(values) == 6:
        low, high = np.minimum(values[:3], values[3:]), np.maximum(values[:3], values[3:])
        return TargetRegion(low=low, high=high)
    if len(values) == 3:
        return TargetRegion(centre=values)
    if len(values) == 4 and values[3] > 0:
        return TargetRegion(centre=values[:3], radius=float(values[3]))
    raise ValueError(f"target region {text!r}: expected {forms}")


def on_region(X_WG: np.ndarray, region: np.ndarray, tcp_offset: float, threshold: float):
    """(M,) bool: grasp centres within ``threshold`` (m) of a region point (the TG rule)."""
    from drake_grasp.poses import grasp_centers

    centres = grasp_centers(np.asarray(X_WG), tcp_offset)
    d = np.linalg.norm(centres[:, None] - np.asarray(region)[None], axis=-1).min(1)
    return d <= threshold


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


def region_mask(cloud: np.ndarray, part: np.ndarray) -> np.ndarray:
    """(P,) float 0/1: the cloud points of a part (each part point marks its nearest point)."""
    nearest = np.argmin(np.linalg.norm(part[:, None] - cloud[None], axis=-1), axis=1)
    mask = np.zeros(len(cloud))
    mask[nearest] = 1.0
    return mask
