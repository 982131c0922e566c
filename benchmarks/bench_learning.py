"""CGDF speed: training steps per second and generated grasps per second, per config preset.

For each preset (``tiny`` and ``small``; ``paper`` too where a CUDA device is present, or when
named) in one run:

- training: steps/s of the full step (encoder, 30 query points per grasp, the denoising loss's
  double backward, the SDF loss, Adam) on a synthetic batch of the preset's size
  (``train.objects_per_batch`` clouds of ``data.num_points`` points, ``data.grasps_per_object``
  grasps and ``data.sdf_points_per_object`` SDF points each), after warm-up steps;
- sampling: grasps/s of the preset's whole Langevin schedule (T annealing steps x k inner
  steps + T_fit steps) for ``--samples`` grasps on one cloud.

Synthetic data measure the same arithmetic as a data set (the shapes are what matter). Timings on
a shared machine are noisy: compare the presets within one run.

Usage: python benchmarks/bench_learning.py [--presets tiny small] [--steps 20] [--samples 64]
       [--device cpu|cuda|auto] [--threads N] [--json OUT]
"""

from __future__ import annotations

import argparse
import json
import time

import torch

import drake_grasp as dg
from learning.cgdf.config import preset_config
from learning.cgdf.model import CGDF, gripper_query_points
from learning.cgdf.sampler import sample_grasps
from learning.cgdf.spec import step_losses
from learning.diffusion.se3 import random_rotations
from learning.training.loop import resolve_device


def synthetic_batch(config, device, generator) -> dict:
    B, P = config.train.objects_per_batch, config.data.num_points
    G, S = config.data.grasps_per_object, config.data.sdf_points_per_object
    grasps = torch.eye(4).repeat(B, G, 1, 1)
    grasps[..., :3, :3] = random_rotations(B * G, generator=generator).view(B, G, 3, 3)
    grasps[..., :3, 3] = 0.1 * torch.randn(B, G, 3, generator=generator)
    batch = {
        "cloud": 0.2 * torch.randn(B, P, 3, generator=generator),
        "grasps": grasps,
        "sdf_points": 0.3 * torch.randn(B, S, 3, generator=generator),
        "sdf": 0.05 * torch.randn(B, S, generator=generator),
        "t": 1e-5 + torch.rand(B, G, generator=generator),
        "z": torch.randn(B, G, 6, generator=generator),
    }
    return {k: v.to(device) for k, v in batch.items()}


def _sync(device):
    if device.type == "cuda":
        torch.cuda.synchronize()


def bench_preset(name: str, *, steps: int, samples: int, device) -> dict:
    config = preset_config(name)
    gripper = dg.load_gripper("panda_hand")
    torch.manual_seed(0)
    model = CGDF(config.model, gripper_query_points(gripper, config.model.query_points)).to(device)
    optimiser = torch.optim.Adam(model.parameters(), lr=config.train.lr)
    generator = torch.Generator().manual_seed(0)
    batch = synthetic_batch(config, device, generator)
    warmup = 2

    def step():
        total, _, _ = step_losses(model, batch, config)
        optimiser.zero_grad(set_to_none=True)
        total.backward()
        optimiser.step()

    for _ in range(warmup):
        step()
    _sync(device)
    start = time.perf_counter()
    for _ in range(steps):
        step()
    _sync(device)
    train_seconds = time.perf_counter() - start
    model.eval()
    cloud = batch["cloud"][0].cpu().numpy()
    sample_grasps(model, cloud, 4, config=config, seed=0)  # warm-up
    _sync(device)
    start = time.perf_counter()
    sample_grasps(model, cloud, samples, config=config, seed=0)
    _sync(device)
    sample_seconds = time.perf_counter() - start
    s = config.sampler
    return {
        "preset": name,
        "parameters": sum(p.numel() for p in model.parameters()),
        "batch": f"{config.train.objects_per_batch} x {config.data.grasps_per_object}",
        "train_steps_per_s": steps / train_seconds,
        "grasps_per_s": samples / sample_seconds,
        "langevin_evaluations": s.steps * s.inner_steps + s.fit_steps,
        "samples": samples,
        "steps": steps,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--presets", nargs="+", help="default: tiny small (+ paper on CUDA)")
    parser.add_argument("--steps", type=int, default=20, help="timed training steps")
    parser.add_argument("--samples", type=int, default=64, help="grasps sampled")
    parser.add_argument("--device", default="auto", choices=("cpu", "cuda", "auto"))
    parser.add_argument("--threads", type=int, help="torch CPU threads (default: torch's)")
    parser.add_argument("--json", help="write the results as JSON here")
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    device = resolve_device(args.device)
    presets = args.presets or ["tiny", "small"] + (["paper"] if device.type == "cuda" else [])
    name = torch.cuda.get_device_name(device) if device.type == "cuda" else "cpu"
    print(f"device: {name}, torch {torch.__version__}, {torch.get_num_threads()} CPU threads")
    rows = [bench_preset(p, steps=args.steps, samples=args.samples, device=device) for p in presets]
    print(
        f"{'preset':8} {'params':>10} {'batch':>9} {'train steps/s':>14} {'grasps/s':>10} "
        f"{'E evals':>8}"
    )
    for r in rows:
        print(
            f"{r['preset']:8} {r['parameters']:>10,} {r['batch']:>9} "
            f"{r['train_steps_per_s']:>14.2f} {r['grasps_per_s']:>10.1f} "
            f"{r['langevin_evaluations']:>8}"
        )
    if len(rows) > 1:
        base = rows[0]
        for r in rows[1:]:
            print(
                f"{r['preset']} vs {base['preset']}: training "
                f"{base['train_steps_per_s'] / r['train_steps_per_s']:.1f}x slower per step, "
                f"sampling {base['grasps_per_s'] / r['grasps_per_s']:.1f}x slower per grasp"
            )
    if args.json:
        with open(args.json, "w") as handle:
            json.dump({"device": name, "rows": rows}, handle, indent=2)


if __name__ == "__main__":
    main()
