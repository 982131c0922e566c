"""``drake-grasp build``: build a DG16M-style data set, one HDF5 file per object.

    drake-grasp build --objects bucket chair --object-seeds 0 1 --out data/ --workers 2
    drake-grasp build --meshes my_meshes/ --out data/ --gripper panda_hand robotiq_2f85
    drake-grasp build --objects all --out data/ --ray local --resume

Prints a progress bar over objects and labelled pairs, then a summary table; writes
``build_log.jsonl`` in the output folder (one line per object: status, reason, counts, timings).
The exit status is 0 when every object was built (or skipped by --resume), 1 when some failed.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path


def register(subparsers) -> None:
    build = subparsers.add_parser("build", help="build a labelled dual-arm grasp data set")
    source = build.add_mutually_exclusive_group(required=True)
    source.add_argument(
        "--objects",
        nargs="+",
        metavar="NAME",
        help="library object names, or 'all' for every category",
    )
    source.add_argument("--meshes", metavar="DIR", help="folder of mesh files (one object each)")
    build.add_argument(
        "--object-seeds",
        nargs="+",
        type=int,
        default=[0],
        metavar="S",
        help="dimension seeds of each library object (files NAME_sS.h5)",
    )
    build.add_argument("--out", required=True, metavar="DIR", help="output folder")
    build.add_argument(
        "--singles",
        type=int,
        default=500,
        metavar="N",
        help="single-arm grasps per gripper and object (DG16M: 500)",
    )
    build.add_argument(
        "--preset",
        default="physical",
        choices=("physical", "dg16m"),
        help="physics preset of the force-closure labels",
    )
    build.add_argument(
        "--gripper",
        nargs="+",
        default=["panda_hand"],
        metavar="NAME",
        help="gripper, or left and right grippers (e.g. panda_hand robotiq_2f85)",
    )
    build.add_argument(
        "--max-passing",
        type=int,
        default=2000,
        metavar="N",
        help="passing pairs kept per object (DG16M: 2000)",
    )
    build.add_argument(
        "--workers",
        type=int,
        default=os.cpu_count() or 1,
        metavar="N",
        help="worker processes, one object each (or CPUs of a local Ray cluster); default: "
        "the number of CPUs",
    )
    build.add_argument(
        "--ray",
        metavar="ADDRESS",
        default=None,
        help="run as Ray tasks: 'local', 'auto' or ray://host:port",
    )
    build.add_argument(
        "--resume", action="store_true", help="skip objects already built with this configuration"
    )
    build.add_argument("--seed", type=int, default=0, help="build seed")
    build.add_argument("--no-progress", action="store_true", help="no progress bar")
    build.add_argument("--json", action="store_true", help="print the summary as JSON")
    build.set_defaults(handler=run_build)


def make_config(args: argparse.Namespace):
    """The ``BuildConfig`` of the command-line arguments."""
    from drake_grasp.pipeline import BuildConfig, LabelConfig
    from drake_grasp.sampling import SamplingConfig

    if len(args.gripper) not in (1, 2):
        raise ValueError(f"--gripper takes one or two names, got {len(args.gripper)}")
    if args.singles < 2:
        raise ValueError(f"--singles must be at least 2, got {args.singles}")
    grippers = (args.gripper[0], args.gripper[-1])
    return BuildConfig(
        grippers=grippers,
        sampling=SamplingConfig(num_grasps=args.singles),
        labels=LabelConfig(preset=args.preset, max_passing=args.max_passing),
        seed=args.seed,
    )


def make_jobs(args: argparse.Namespace):
    from drake_grasp.objects import library_names
    from drake_grasp.pipeline import library_jobs, mesh_jobs

    out = Path(args.out)
    if args.meshes:
        jobs = mesh_jobs(Path(args.meshes), out)
        if not jobs:
            raise ValueError(f"--meshes {args.meshes!r} holds no mesh file (.obj, .stl, .ply, ...)")
        return jobs
    names = library_names() if args.objects == ["all"] else args.objects
    unknown = sorted(set(names) - set(library_names()))
    if unknown:
        raise ValueError(f"unknown library objects {unknown}; see 'drake-grasp objects list'")
    return library_jobs(names, args.object_seeds, out)


def summary_rows(results) -> dict:
    done = [r for r in results if r.status == "done"]
    failed = [r for r in results if r.status == "failed"]
    pairs = sum(r.num_pairs for r in done)
    passing = sum(r.num_passing for r in done)
    methods: dict[str, int] = {}
    for r in done:
        for k, v in r.method_counts.items():
            methods[k] = methods.get(k, 0) + v
    return {
        "objects": len(results),
        "done": len(done),
        "skipped": sum(r.status == "skipped" for r in results),
        "failed": len(failed),
        "pairs_labelled": pairs,
        "pairs_passing": passing,
        "passing_fraction": passing / pairs if pairs else 0.0,
        "pairs_saved": sum(r.num_saved for r in done),
        "solver_paths": methods,
    }


def run_build(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from drake_grasp.pipeline import run_jobs
    from drake_grasp.pipeline.build_log import BUILD_LOG_NAME, append_result

    config = make_config(args)
    jobs = make_jobs(args)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    log_path = out / BUILD_LOG_NAME
    start = time.perf_counter()
    objects_bar = tqdm(
        total=len(jobs), desc="objects", unit="obj", disable=args.no_progress, file=sys.stderr
    )
    pairs_bar = tqdm(desc="pairs labelled", unit="pair", disable=args.no_progress, file=sys.stderr)

    with open(log_path, "a") as log:

        def on_result(result) -> None:
            objects_bar.update(1)
            append_result(log, result)
            if result.status == "failed":
                tqdm.write(f"failed: {result.name}: {result.reason}", file=sys.stderr)

        results = run_jobs(
            jobs,
            config,
            workers=args.workers,
            ray_address=args.ray,
            resume=args.resume,
            on_result=on_result,
            on_pairs=pairs_bar.update,
        )
    objects_bar.close()
    pairs_bar.close()
    elapsed = time.perf_counter() - start
    summary = summary_rows(results) | {
        "seconds": elapsed,
        "seconds_per_object": elapsed / max(1, len(results)),
        "failures": {r.name: r.reason for r in results if r.status == "failed"},
        "log": str(log_path),
    }
    if args.json:
        print(json.dumps(summary, indent=2, sort_keys=True))
    else:
        print(
            f"{'object':24s} {'status':8s} {'singles':>9s} {'pairs':>8s} {'passing':>8s} "
            f"{'saved':>6s} {'time (s)':>9s}"
        )
        for r in results:
            fraction = f"{r.num_passing / r.num_pairs:7.1%}" if r.num_pairs else "      -"
            print(
                f"{r.name:24s} {r.status:8s} {r.num_singles[0]:4d}/{r.num_singles[1]:<4d} "
                f"{r.num_pairs:8d} {fraction:>8s} {r.num_saved:6d} {r.seconds:9.1f}"
            )
        print(
            f"objects: {summary['objects']}  done: {summary['done']}  skipped: "
            f"{summary['skipped']}  failed: {summary['failed']}  pairs: "
            f"{summary['pairs_labelled']}  passing: {summary['passing_fraction']:.1%}  "
            f"time: {elapsed:.1f} s ({summary['seconds_per_object']:.1f} s/object)"
        )
        for name, reason in summary["failures"].items():
            print(f"failed {name}: {reason}")
        print(f"log: {log_path}")
    return 1 if summary["failed"] else 0
