"""Dual-arm pairs generated per second: DAGDiff against CGDF-farthest, per config preset.

For each preset (``small``; ``paper`` too where a CUDA device is present, or when named), on
one library object's cloud (``--object``, ``data.num_points`` surface points) in one run:

- DAGDiff: ``--pairs`` pairs by the preset's whole guided schedule (T annealing steps x inner
  steps, T_fit fit steps, S refinement steps with FC and collision guidance);
- DAGDiff again with the weights left in autograd (the sampler before
  ``learning.diffusion.langevin.frozen_parameters``; the same samples): the reference of
  that change;
- DAGDiff without FC guidance (collision guidance alone; ``--no-fc-guidance``);
- CGDF-farthest: 2 x ``--pairs`` single grasps by CGDF's Langevin schedule, then the
  farthest-region pairing (``learning.generation.pairs.farthest_region_pairs``, its
  gripper-collision checks included); pairs/s counts the pairs it returns;
- DAGDiff and CGDF-farthest again with the feature net as written before its input layers'
  weights were split between the static part and the time (``concatenated_forward``,
  ``concatenated_query_outputs``; the same samples to rounding): the reference of that change.

Untrained models of the preset's sizes: the arithmetic, not the weights, sets the time. The
thesis' goal is 64 pairs in under 10 s at small size on this CPU. Timings on a shared machine
are noisy: compare the two methods within one run (the ratio).

``--checked``: generation checked by Drake (issue 25 item 3; goal 64 pairs in < 20 s on this
CPU) instead. The shipped ``learning/checkpoints/dagdiff_small.pt`` (or ``--ckpt``) on each
``--objects`` library object, ``learning.dagdiff.generate.generate`` end to end (checkpoint,
cloud, scene, sampling, check, ranking; no file), checked and ``raw`` interleaved in one run:
here the weights set the time, through the share of pairs that pass. Each run's stages are
timed apart (medians): the sampling (``sample_chains``), the demotion
(``predicted_colliding``), the centring (``DrakeCheck.centred_pairs``) and the check
(``DrakeCheck.pairs``). Beside the
checkpoint as it is, in the same run: its sampler at ``sampler.precision`` "float32" and
"bfloat16" (copies of the checkpoint that differ in that field only); both with the feature
net as it was written before its weights were split between the static input and the time
(``concatenated_forward``, ``concatenated_query_outputs``: the time embedded per query point,
and the query points read again for the FC head's time); and the reference, the path before
2026-12-25: float32, the tri-planes sampled by the training mode's twice-differentiable
``bilinear_sample`` instead of eval mode's ``grid_sample``, the demotion reading every surface
point of every pair (``whole_grid``) instead of a coarse pass first, and the concatenated
feature net.

Usage: python benchmarks/bench_generation.py [--presets small] [--pairs 64] [--object bar]
       [--device cpu|cuda|auto] [--threads N] [--repeats 3] [--json OUT]
       python benchmarks/bench_generation.py --checked [--objects bar bucket] [--pairs 64]
       [--threads 1] [--repeats 3] [--json OUT]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import time
from pathlib import Path
from unittest import mock

import numpy as np
import torch

import drake_grasp as dg
from learning.cgdf.config import preset_config as cgdf_preset
from learning.cgdf.model import CGDF, FeatureNet
from learning.cgdf.sampler import sample_grasps
from learning.cgdf.spec import build_model as build_cgdf
from learning.dagdiff.config import preset_config as dagdiff_preset
from learning.dagdiff.model import build_dagdiff
from learning.dagdiff.sampler import sample_pairs
from learning.generation.objects import object_cloud
from learning.generation.pairs import farthest_region_pairs
from learning.training.loop import resolve_device


def _sync(device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize()


def bench_preset(name: str, *, pairs: int, object_name: str, device, repeats: int) -> dict:
    """Median seconds and pairs/s of both methods at one preset (runs interleaved)."""
    torch.manual_seed(0)
    gripper = dg.load_gripper("panda_hand")
    dagdiff_config, cgdf_config = dagdiff_preset(name), cgdf_preset(name)
    cloud = object_cloud(dg.load_object(object_name), dagdiff_config.data.num_points, 0)
    dagdiff = build_dagdiff(dagdiff_config, (gripper, gripper)).to(device).eval()
    cgdf = build_cgdf(cgdf_config, gripper.name).to(device).eval()

    def run_dagdiff():
        X, _ = sample_pairs(dagdiff, cloud, pairs, config=dagdiff_config, seed=0)
        return X

    def run_cgdf():
        singles, energy = sample_grasps(cgdf, cloud, 2 * pairs, config=cgdf_config, seed=0)
        paired, _ = farthest_region_pairs(
            singles, energy, cloud, (gripper, gripper), pairs, regions=cgdf_config.sampler.regions
        )
        return paired

    def run_dagdiff_no_fc_guidance():
        X, _ = sample_pairs(dagdiff, cloud, pairs, config=dagdiff_config, seed=0, fc_guidance=False)
        return X

    def run_dagdiff_weights_tracked():
        # The reference: the sampler before ``frozen_parameters``, autograd recording the
        # weights' paths too (the same samples).
        with mock.patch("learning.dagdiff.sampler.frozen_parameters", contextlib.nullcontext):
            return run_dagdiff()

    def concatenated(run):
        # The reference of the split feature net: the time embedded per query point and the
        # points read again for each time (the same samples to rounding).
        def run_concatenated():
            with (
                mock.patch.object(FeatureNet, "forward", concatenated_forward),
                mock.patch.object(CGDF, "query_outputs", concatenated_query_outputs),
            ):
                return run()

        return run_concatenated

    runs = (
        ("dagdiff", run_dagdiff),
        ("dagdiff_weights_tracked", run_dagdiff_weights_tracked),
        ("dagdiff_no_fc_guidance", run_dagdiff_no_fc_guidance),
        ("dagdiff_concatenated", concatenated(run_dagdiff)),
        ("cgdf", run_cgdf),
        ("cgdf_concatenated", concatenated(run_cgdf)),
    )
    times: dict[str, list[float]] = {method: [] for method, _ in runs}
    for _ in range(repeats):
        for method, run in runs:
            _sync(device)
            started = time.perf_counter()
            result = run()
            _sync(device)
            times[method].append(time.perf_counter() - started)
            if method == "dagdiff":
                X = result
            elif method == "cgdf":
                paired = result
    dagdiff_seconds = float(np.median(times["dagdiff"]))
    cgdf_seconds = float(np.median(times["cgdf"]))
    return {
        "preset": name,
        "pairs_asked": pairs,
        "dagdiff_pairs": len(X),
        "dagdiff_seconds": dagdiff_seconds,
        "dagdiff_pairs_per_s": len(X) / dagdiff_seconds,
        "dagdiff_weights_tracked_seconds": float(np.median(times["dagdiff_weights_tracked"])),
        "dagdiff_no_fc_guidance_seconds": float(np.median(times["dagdiff_no_fc_guidance"])),
        "dagdiff_steps": dagdiff_config.sampler.steps * dagdiff_config.sampler.inner_steps
        + dagdiff_config.sampler.fit_steps
        + dagdiff_config.sampler.refine_steps,
        "dagdiff_concatenated_seconds": float(np.median(times["dagdiff_concatenated"])),
        "cgdf_concatenated_seconds": float(np.median(times["cgdf_concatenated"])),
        "cgdf_farthest_pairs": len(paired),
        "cgdf_farthest_seconds": cgdf_seconds,
        "cgdf_farthest_pairs_per_s": len(paired) / cgdf_seconds,
        "repeats": repeats,
        "dagdiff_seconds_all": times["dagdiff"],
        "dagdiff_weights_tracked_seconds_all": times["dagdiff_weights_tracked"],
        "cgdf_farthest_seconds_all": times["cgdf"],
    }


CHECKED_VARIANTS = (
    "checked",
    "checked_float32",
    "checked_bfloat16",
    "checked_concatenated",
    "checked_bfloat16_concatenated",
    "checked_reference",
)
"""The checked runs of ``bench_checked``: the checkpoint as it is, at each sampler precision;
the feature net as written before its split (``concatenated_query_outputs``), in float32 and
bfloat16; and the reference (float32, the hand-written tri-plane lookup, the whole-grid
demotion, the concatenated feature net)."""

CONCATENATED = ("checked_concatenated", "checked_bfloat16_concatenated", "checked_reference")


def concatenated_forward(self, static, time):
    """``FeatureNet.forward`` as it was before 2026-12-25 (late): the time embedding
    concatenated to every point's input, the whole input again before the skip layer."""
    x = torch.cat([static, time.expand(*static.shape[:-1], -1)], -1)
    h = x
    for i, layer in enumerate(self.layers):
        if i == self.skip and i > 0:
            h = torch.cat([h, x], -1)
        h = self.dropout(torch.relu(layer(h)))
    return self.out(h)


def concatenated_query_outputs(self, context, p_WQ, times):
    """``CGDF.query_outputs`` as it was before 2026-12-25 (late): the query points read and
    the whole feature net run again for each time, the time embedded per query point."""
    B, G, Q = p_WQ.shape[:3]
    points = p_WQ.reshape(B, G * Q, 3)
    outputs = []
    for t in times:
        t_Q = t[..., None].expand(B, G, Q).reshape(B, -1)
        static = self.point_static(context, points)
        outputs.append(self.features(static, self.time_features(t_Q)).reshape(B, G, -1))
    return outputs


def checkpoint_variants(ckpt, folder) -> dict:
    """The checkpoint (None: the shipped) and copies of it in ``folder`` at each
    ``sampler.precision``, keyed as ``CHECKED_VARIANTS``."""
    from learning.registry import shipped_checkpoint
    from learning.training.checkpoints import read_checkpoint, save_checkpoint

    source = ckpt or shipped_checkpoint("dagdiff")
    paths, state = {"checked": source}, read_checkpoint(source)
    for precision in ("float32", "bfloat16"):
        state["config"]["sampler"]["precision"] = precision
        paths[f"checked_{precision}"] = save_checkpoint(Path(folder) / f"{precision}.pt", state)
    paths["checked_reference"] = paths["checked_float32"]
    paths["checked_concatenated"] = paths["checked_float32"]
    paths["checked_bfloat16_concatenated"] = paths["checked_bfloat16"]
    return paths


def whole_grid(model, cloud, X_WG, grippers, clearance, *, context=None):
    """``predicted_colliding`` as it was before 2026-12-25: every surface point of every pair."""
    import torch

    from learning.dagdiff.arm_separation import ArmSeparation
    from learning.dagdiff.predicted_collisions import predicted_clearance

    near = predicted_clearance(model, cloud, X_WG, grippers, context=context).min(1) < clearance
    return near | ArmSeparation(grippers).colliding(torch.as_tensor(np.asarray(X_WG))).numpy()


def bench_checked(object_name: str, *, pairs: int, repeats: int, ckpt=None) -> dict:
    """Median seconds of ``pairs`` checked DAGDiff pairs on one object in each of
    ``CHECKED_VARIANTS``, and raw ones (``ckpt``: the checkpoint, None the shipped one)."""
    import tempfile

    import learning.dagdiff.generate as dagdiff_generate
    import learning.networks.encoders as encoders
    from learning.dagdiff.generate import generate
    from learning.generation.checked import DrakeCheck

    # Where each run's time goes: ``generate``'s stages, timed where it calls them.
    stages = {
        "sampling": (dagdiff_generate, "sample_chains"),
        "demotion": (dagdiff_generate, "predicted_colliding"),
        "centring": (DrakeCheck, "centred_pairs"),
        "check": (DrakeCheck, "pairs"),
    }
    seconds: dict[str, float] = {}

    def timed(stage, function):
        def timed_function(*args, **kwargs):
            started = time.perf_counter()
            try:
                return function(*args, **kwargs)
            finally:
                seconds[stage] += time.perf_counter() - started

        return timed_function

    methods = ("raw", *CHECKED_VARIANTS)
    times: dict[str, list[float]] = {method: [] for method in methods}
    stage_seconds = {method: {stage: [] for stage in stages} for method in methods}
    with tempfile.TemporaryDirectory() as folder:
        paths = checkpoint_variants(ckpt, folder) | {"raw": ckpt}
        for _ in range(repeats):
            for method in methods:
                run = contextlib.ExitStack()
                if method in CONCATENATED:
                    run.enter_context(
                        mock.patch.object(FeatureNet, "forward", concatenated_forward)
                    )
                    run.enter_context(
                        mock.patch.object(CGDF, "query_outputs", concatenated_query_outputs)
                    )
                if method == "checked_reference":
                    # The lookup that training differentiates twice; every point read.
                    run.enter_context(
                        mock.patch.object(encoders, "grid_lookup", encoders.bilinear_sample)
                    )
                    run.enter_context(
                        mock.patch.object(dagdiff_generate, "predicted_colliding", whole_grid)
                    )
                for stage, (owner, name) in stages.items():
                    run.enter_context(
                        mock.patch.object(owner, name, timed(stage, getattr(owner, name)))
                    )
                seconds.update(dict.fromkeys(stages, 0.0))
                started = time.perf_counter()
                with run:
                    result = generate(
                        paths[method], object=object_name, n=pairs, raw=method == "raw"
                    )
                times[method].append(time.perf_counter() - started)
                for stage in stages:
                    stage_seconds[method][stage].append(seconds[stage])
                if method == "checked":
                    checked = result
    check = checked.check
    return {
        "object": object_name,
        "checkpoint": str(ckpt) if ckpt else "shipped",
        "pairs_asked": pairs,
        "raw_seconds": float(np.median(times["raw"])),
        **{f"{method}_seconds": float(np.median(times[method])) for method in CHECKED_VARIANTS},
        **{
            f"{method}_ratio_to_reference": float(
                np.median(times[method]) / np.median(times["checked_reference"])
            )
            for method in CHECKED_VARIANTS
        },
        "check_query_seconds": float(
            np.median(
                np.add(stage_seconds["checked"]["centring"], stage_seconds["checked"]["check"])
            )
        ),
        **{
            f"{method}_{stage}_seconds": float(np.median(values))
            for method, by_stage in stage_seconds.items()
            for stage, values in by_stage.items()
        },
        "checked_pairs": len(checked.pairs),
        "shortfall": checked.shortfall,
        "sampled": check["counts"]["pairs"]["sampled"],
        "passed": check["counts"]["pairs"]["passed"],
        "factor": check["factor"],
        "rounds": check["rounds"],
        "seconds_all": times,
        "repeats": repeats,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--presets", nargs="+", help="presets (default: small, + paper on CUDA)")
    parser.add_argument("--pairs", type=int, default=64, help="pairs asked of each method")
    parser.add_argument("--object", default="bar", help="library object whose cloud is used")
    parser.add_argument("--device", default="cpu", choices=("cpu", "cuda", "auto"))
    parser.add_argument("--threads", type=int, help="torch CPU threads")
    parser.add_argument("--repeats", type=int, default=3, help="runs of each (medians)")
    parser.add_argument("--json", help="also write the figures to this JSON file")
    parser.add_argument("--checked", action="store_true", help="time checked generation")
    parser.add_argument("--objects", nargs="+", default=["bar"], help="--checked's objects")
    parser.add_argument("--ckpt", help="--checked's DAGDiff checkpoint (default: the shipped)")
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    if args.checked:
        rows = [
            bench_checked(o, pairs=args.pairs, repeats=args.repeats, ckpt=args.ckpt)
            for o in args.objects
        ]
        for row in rows:
            print(
                f"{row['object']:8s} (medians of {args.repeats}) checked {row['checked_pairs']} "
                f"of {row['pairs_asked']} pairs in {row['checked_seconds']:.2f} s (the check "
                f"{row['check_query_seconds']:.2f} s; {row['sampled']} sampled, "
                f"{row['passed']} passed, factor {row['factor']:.2f}, {row['rounds']} rounds); "
                f"raw {row['pairs_asked']} pairs in {row['raw_seconds']:.2f} s"
            )
            for method in CHECKED_VARIANTS:
                stages = ", ".join(
                    f"{stage} {row[f'{method}_{stage}_seconds']:.2f}"
                    for stage in ("sampling", "demotion", "centring", "check")
                )
                print(
                    f"    {method:30s} {row[f'{method}_seconds']:7.2f} s, "
                    f"{row[f'{method}_ratio_to_reference']:.3f} x the reference ({stages} s)"
                )
        if args.json:
            with open(args.json, "w") as handle:
                json.dump(rows, handle, indent=2)
        return
    device = resolve_device(args.device)
    presets = args.presets or (["small", "paper"] if device.type == "cuda" else ["small"])
    where = torch.cuda.get_device_name(device) if device.type == "cuda" else "CPU"
    print(f"device: {where}, torch threads {torch.get_num_threads()}, object {args.object}")
    rows = []
    for name in presets:
        row = bench_preset(
            name, pairs=args.pairs, object_name=args.object, device=device, repeats=args.repeats
        )
        rows.append(row)
        ratio = row["dagdiff_pairs_per_s"] / max(row["cgdf_farthest_pairs_per_s"], 1e-12)
        print(
            f"{name:6s} (medians of {args.repeats}) DAGDiff {row['dagdiff_pairs']} pairs in "
            f"{row['dagdiff_seconds']:.2f} s "
            f"({row['dagdiff_pairs_per_s']:.1f} pairs/s, {row['dagdiff_steps']} steps); "
            f"CGDF-farthest {row['cgdf_farthest_pairs']} pairs in "
            f"{row['cgdf_farthest_seconds']:.2f} s ({row['cgdf_farthest_pairs_per_s']:.1f} "
            f"pairs/s); ratio DAGDiff / CGDF-farthest {ratio:.2f}; DAGDiff with the "
            f"weights in autograd {row['dagdiff_weights_tracked_seconds']:.2f} s (frozen / "
            f"tracked {row['dagdiff_seconds'] / row['dagdiff_weights_tracked_seconds']:.3f}); "
            f"without FC guidance {row['dagdiff_no_fc_guidance_seconds']:.2f} s (/ guided "
            f"{row['dagdiff_no_fc_guidance_seconds'] / row['dagdiff_seconds']:.3f}); the "
            f"concatenated feature net: DAGDiff {row['dagdiff_concatenated_seconds']:.2f} s "
            f"(split / concatenated "
            f"{row['dagdiff_seconds'] / row['dagdiff_concatenated_seconds']:.3f}), CGDF-farthest "
            f"{row['cgdf_concatenated_seconds']:.2f} s (split / concatenated "
            f"{row['cgdf_farthest_seconds'] / row['cgdf_concatenated_seconds']:.3f})"
        )
    if args.json:
        with open(args.json, "w") as handle:
            json.dump(rows, handle, indent=2)


if __name__ == "__main__":
    main()
