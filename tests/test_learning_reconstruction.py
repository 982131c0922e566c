"""The SDF reconstruction metric: Chamfer distance, marching cubes of an SDF, a trained model.

References are independent of the code under test: the exact distances between a cube and its
scaled copy (by hand, the rim term by scipy quadrature), and the analytic SDF of a box as a
stand-in "model" whose SDF head is exact.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh
from scipy import integrate

from drake_grasp.cli import main
from learning.cgdf.reconstruction import (
    chamfer_distance,
    directed_mean_distance,
    grid_points,
    predicted_surface,
    reconstruction_chamfer,
    surface_chamfer,
)
from learning.training.loop import train

torch.set_num_threads(1)
SAMPLES = 100_000


class BoxSDF:
    """A stand-in model whose SDF head is the exact SDF of an axis-aligned box (m, + outside)."""

    def __init__(self, extents, centre):
        self.half = torch.as_tensor(extents, dtype=torch.float64) / 2
        self.centre = torch.as_tensor(centre, dtype=torch.float64)
        self.encoded = 0

    def encode(self, cloud):
        self.encoded += 1
        return None

    def sdf(self, context, p):
        q = (p.double() - self.centre).abs() - self.half
        return q.clamp(min=0).norm(dim=-1) + q.max(-1).values.clamp(max=0)


def box(extents, centre=(0.0, 0.0, 0.0)) -> trimesh.Trimesh:
    return trimesh.creation.box(
        extents, transform=trimesh.transformations.translation_matrix(centre)
    )


EXTENTS = np.array([0.2, 0.1, 0.06])
CENTRE = np.array([0.3, -0.1, 0.05])


def test_chamfer_of_identical_samplings_is_zero_and_symmetric():
    rng = np.random.default_rng(0)
    points, _ = trimesh.sample.sample_surface(box(EXTENTS, CENTRE), 5000, seed=rng)
    assert chamfer_distance(points, points) == 0.0
    other = points + rng.normal(0, 0.01, points.shape)
    assert chamfer_distance(points, other) == pytest.approx(chamfer_distance(other, points))
    # Two points against one: directed means 0.5 (each to the nearest) and 0 -> 0.25.
    a = np.array([[0.0, 0, 0], [1.0, 0, 0]])
    b = np.array([[0.0, 0, 0]])
    assert directed_mean_distance(a, b) == 0.5 and chamfer_distance(a, b) == 0.25
    with pytest.raises(ValueError, match="points_b"):
        chamfer_distance(a, np.zeros((0, 3)))


@pytest.mark.parametrize("e", [0.05, 0.1, 0.2])
def test_chamfer_of_a_cube_and_its_scaled_copy_is_the_hand_value(e):
    a = 0.1
    d = e * a / 2  # every point of the small cube is at e a / 2 from the big cube's surface
    b = (1 + e) * a

    # A point of the big cube's face z = b/2 is at sqrt(du^2 + dv^2 + d^2) of the small cube,
    # du, dv its overhang beyond the small face: d over the a x a centre, more on the rims of
    # width w = e a / 2 (4 strips, 4 corners).
    w = (b - a) / 2
    strip = integrate.quad(lambda x: np.hypot(x, d), 0, w)[0]
    corner = integrate.dblquad(lambda y, x: np.sqrt(x * x + y * y + d * d), 0, w, 0, w)[0]
    big_to_small = (a * a * d + 4 * a * strip + 4 * corner) / b**2
    hand = 0.5 * (d + big_to_small)
    assert d <= big_to_small <= d * (1 + 2 * e)  # the rims add a little, O(e)
    rng = np.random.default_rng(1)
    small_points, _ = trimesh.sample.sample_surface(box([a] * 3), SAMPLES, seed=rng)
    big_points, _ = trimesh.sample.sample_surface(box([b] * 3), SAMPLES, seed=rng)
    # Nearest samples, not nearest surface points: a small positive bias (sample spacing
    # ~0.8 mm here, sqrt(d^2 + r^2) - d).
    assert directed_mean_distance(small_points, big_points) == pytest.approx(d, rel=0.02)
    assert chamfer_distance(small_points, big_points) == pytest.approx(hand, rel=0.02)
    assert chamfer_distance(small_points, big_points) >= 0.999 * hand


def test_grid_has_cubic_cells_covering_the_bounds():
    bounds = np.array([[0.0, -0.1, 0.2], [0.5, 0.05, 0.3]])
    points, shape, cell = grid_points(bounds, 11)
    assert cell == pytest.approx(0.05) and shape == (11, 4, 3)
    np.testing.assert_allclose(points[0], bounds[0])
    assert (points.max(0) >= bounds[1] - 1e-12).all()
    assert (points.max(0) < bounds[1] + cell).all()


@pytest.mark.parametrize("resolution", [24, 48])
def test_marching_cubes_of_the_true_box_sdf_recovers_the_box(resolution):
    true = box(EXTENTS, CENTRE)
    cloud, _ = trimesh.sample.sample_surface(true, 500, seed=0)
    model = BoxSDF(EXTENTS, CENTRE)
    surface = predicted_surface(model, cloud, resolution, margin=0.02, batch=1000)
    cell = surface.metadata["cell_size"]
    assert cell == pytest.approx((EXTENTS.max() + 0.04) / (resolution - 1))
    assert model.encoded == 1  # the cloud is encoded once, the grid goes through in batches
    assert surface.is_watertight and surface.volume > 0  # outward normals
    assert surface.volume == pytest.approx(true.volume, rel=0.05)
    np.testing.assert_allclose(surface.bounds, true.bounds, atol=0.5 * cell)
    chamfer, _, _ = surface_chamfer(surface, true, samples=SAMPLES, seed=0)
    floor, _, _ = surface_chamfer(true, true, samples=SAMPLES, seed=0)  # sampling alone
    assert floor < chamfer < floor + 0.1 * cell


@pytest.mark.parametrize("e", [0.1, 0.2])
def test_a_scaled_box_sdf_gives_the_scaled_box_chamfer(e):
    true = box(EXTENTS, CENTRE)
    cloud, _ = trimesh.sample.sample_surface(true, 500, seed=0)
    surface = predicted_surface(BoxSDF((1 + e) * EXTENTS, CENTRE), cloud, 32, margin=0.04)
    cell = surface.metadata["cell_size"]
    measured, _, _ = surface_chamfer(surface, true, samples=SAMPLES, seed=0)
    expected, _, _ = surface_chamfer(box((1 + e) * EXTENTS, CENTRE), true, samples=SAMPLES)
    assert abs(measured - expected) < 0.1 * cell
    # Faces move by e/2 times each extent: the Chamfer distance is near their area average
    # (points near an edge are closer to the neighbouring face, the rims farther).
    areas = np.array([EXTENTS[1] * EXTENTS[2], EXTENTS[0] * EXTENTS[2], EXTENTS[0] * EXTENTS[1]])
    face_mean = float(areas @ (e * EXTENTS / 2) / areas.sum())
    assert 0.85 * face_mean < measured < 1.15 * face_mean


def test_no_zero_level_set_is_a_clear_error():
    cloud = np.random.default_rng(0).uniform(-0.05, 0.05, (100, 3))
    far = BoxSDF(EXTENTS, CENTRE + 10.0)  # the box lies outside the grid: SDF > 0 everywhere
    with pytest.raises(ValueError, match="no zero level set"):
        predicted_surface(far, cloud, 8)


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    """A tiny CGDF trained on a suitcase (nearly a box: its SDF head learns a surface fast)."""
    data = tmp_path_factory.mktemp("recon_data")
    argv = ["build", "--objects", "suitcase", "--object-seeds", "0", "--singles", "40"]
    argv += ["--max-passing", "20", "--out", str(data), "--workers", "1", "--no-progress"]
    assert main(argv) == 0
    out = tmp_path_factory.mktemp("recon_run")
    return train(data, out=out, config="tiny", steps=200, progress=False).checkpoint


def test_a_tiny_trained_models_surface_has_a_finite_chamfer(checkpoint):
    result = reconstruction_chamfer(
        checkpoint, object="suitcase", object_seed=0, resolution=32, samples=20000
    )
    assert result.learner == "cgdf" and result.object_name == "suitcase_s0"
    assert len(result.predicted.faces) > 0
    assert np.isfinite(result.chamfer) and result.chamfer > 0
    assert result.chamfer == pytest.approx(
        0.5 * (result.predicted_to_true + result.true_to_predicted)
    )
    assert result.chamfer_mm == pytest.approx(1000 * result.chamfer)
    # The surface lies around the object: no farther from it than the object is large.
    assert result.chamfer < np.linalg.norm(result.true_mesh.extents)
    with pytest.raises(ValueError, match="one of object= and mesh="):
        reconstruction_chamfer(checkpoint)
