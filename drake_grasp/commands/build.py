"""``drake-grasp build``: build a DG16M-style data set, one HDF5 file per object.

    drake-grasp build --objects bucket chair --object-seeds 0 1 --out data/ --workers 2
    drake-grasp build --meshes my_meshes/ --out data/ --gripper panda_hand robotiq_2f85
    drake-grasp build --objects all --out data/ --ray local --resume

Prints a progress bar over objects and labelled pairs, then a summary table; writes
``build_log.jsonl`` in the output folder (one line per object: status, reason, counts, timings).
The exit status is 0 when every object was built (or skipped by --resume), 1 when some failed,
2 for bad input (found before any work: a bad option or gripper, an output folder that cannot be
written or that another build holds, files there built with another configuration without
--overwrite), 130 when interrupted (the finished objects are logged; --resume continues).
Defaults of the flags that set ``BuildConfig`` fields come from the dataclass, or from
``--config FILE``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from drake_grasp.commands.common import (
    apply_flags,
    count,
    for_command_line,
    load_yaml_config,
    non_negative_int,
    positive_float,
    positive_int,
    print_json,
    replace_field,
)
from drake_grasp.stability.presets import PRESETS

# Flags that set a BuildConfig field (option dest -> dotted field); their defaults are the
# dataclass's (or --config FILE's), declared nowhere else.
CONFIG_FIELDS = {
    "gripper": "grippers",
    "singles": "sampling.num_grasps",
    "preset": "labels.preset",
    "max_passing": "labels.max_passing",
    "seed": "seed",
}

# --labels: label sources stored beside ours, as the quality (a LabelConfig metric) holding them.
LABEL_SOURCES = {"ours": None, "da2": "da2_force_closure"}


def register(subparsers) -> None:
    build = subparsers.add_parser(
        "build",
        help="build a labelled dual-arm grasp data set",
        description=__doc__.splitlines()[0],
    )
    build.set_defaults(handler=run_build, configure=add_options)


def load_config(path: str):
    """The ``BuildConfig`` of a YAML file (fields not given keep their defaults)."""
    from drake_grasp.pipeline import BuildConfig

    return load_yaml_config(BuildConfig, path)


def add_options(build: argparse.ArgumentParser) -> None:
    """Adds the options of ``build`` (defaults from ``BuildConfig``)."""
    from drake_grasp.commands.common import config_defaults
    from drake_grasp.pipeline import BuildConfig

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
        type=non_negative_int,
        default=[0],
        metavar="S",
        help="dimension seeds of each library object (files NAME_sS.h5)",
    )
    build.add_argument("--out", required=True, metavar="DIR", help="output folder")
    build.add_argument(
        "--config",
        metavar="FILE",
        help="BuildConfig YAML file (e.g. a previous build's meta/config); flags override it",
    )
    build.add_argument(
        "--singles",
        type=count(2),
        metavar="N",
        help="single-arm grasps per gripper and object (DG16M: 500)",
    )
    build.add_argument(
        "--preset",
        choices=tuple(PRESETS),
        help="physics preset of the force-closure labels",
    )
    build.add_argument(
        "--labels",
        nargs="+",
        choices=tuple(LABEL_SOURCES),
        metavar="SOURCE",
        help="label sources of the kept pairs: ours (always) and da2 (DA2's released "
        "force-closure test, stored as grasps/qualities/da2_force_closure)",
    )
    build.add_argument(
        "--gripper",
        nargs="+",
        metavar="NAME",
        help="gripper, or left and right grippers (e.g. panda_hand robotiq_2f85)",
    )
    build.add_argument(
        "--max-passing",
        type=positive_int,
        metavar="N",
        help="passing pairs kept per object (DG16M: 2000)",
    )
    build.add_argument(
        "--workers",
        type=positive_int,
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
    build.add_argument(
        "--overwrite",
        action="store_true",
        help="replace files of the output folder built with another configuration",
    )
    build.add_argument("--seed", type=int, help="build seed")
    mesh = build.add_argument_group("with --meshes (every mesh of the folder)")
    mesh.add_argument("--scale", type=positive_float, help="uniform scale (0.001 for mm files)")
    mesh.add_argument("--mass", type=positive_float, help="object mass, kg (default: density)")
    mesh.add_argument(
        "--friction", type=positive_float, help="Coulomb friction coefficient (default: 0.4)"
    )
    build.add_argument("--no-progress", action="store_true", help="no progress bar")
    build.add_argument("--json", action="store_true", help="print the summary as JSON")
    build.set_defaults(
        **config_defaults(BuildConfig(), CONFIG_FIELDS),
        config_loader=load_config,
        config_fields=CONFIG_FIELDS,
        loaded_config=None,
    )


def make_config(args: argparse.Namespace):
    """The ``BuildConfig`` of the command-line arguments (over ``--config FILE`` if given).

    Raises:
        ValueError, FileNotFoundError: a gripper that does not load (found here, in the parent,
            before any work).
    """
    from drake_grasp.grippers import load_gripper
    from drake_grasp.pipeline import BuildConfig

    if len(args.gripper) not in (1, 2):
        raise ValueError(f"--gripper takes one or two names, got {len(args.gripper)}")
    for name in dict.fromkeys(args.gripper):
        try:
            load_gripper(name)
        except (ValueError, FileNotFoundError) as error:
            raise ValueError(f"--gripper {name}: {error}") from None
    args.gripper = [args.gripper[0], args.gripper[-1]]
    config = apply_flags(args.loaded_config or BuildConfig(), args, CONFIG_FIELDS)
    return with_label_sources(config, args.labels or ())


def with_label_sources(config, sources):
    """The config whose ``labels.metrics`` also compute the label ``sources`` (e.g. ["da2"]).

    The metrics are part of the stored build configuration, so a file built without a source
    never counts as built with it: the build refuses to replace it without ``--overwrite``,
    and ``--resume`` does not skip it.
    """
    wanted = [LABEL_SOURCES[s] for s in sources if LABEL_SOURCES[s] is not None]
    missing = [m for m in dict.fromkeys(wanted) if m not in config.labels.metrics]
    if not missing:
        return config
    return replace_field(config, "labels.metrics", [*config.labels.metrics, *missing])


def make_jobs(args: argparse.Namespace):
    from drake_grasp.objects import library_names
    from drake_grasp.pipeline import library_jobs, mesh_jobs

    out = Path(args.out)
    overrides = {k: getattr(args, k) for k in ("scale", "mass", "friction")}
    if args.meshes:
        jobs = mesh_jobs(Path(args.meshes), out)
        if not jobs:
            raise ValueError(f"--meshes {args.meshes!r} holds no mesh file (.obj, .stl, .ply, ...)")
        return [with_overrides(job, **overrides) for job in jobs]
    given = [f"--{k}" for k, v in overrides.items() if v is not None]
    if given:
        raise ValueError(
            f"{', '.join(given)} apply to --meshes only; library objects carry their own"
        )
    names = library_names() if args.objects == ["all"] else args.objects
    unknown = sorted(set(names) - set(library_names()))
    if unknown:
        raise ValueError(f"unknown library objects {unknown}; see 'drake-grasp objects list'")
    return library_jobs(names, args.object_seeds, out)


def with_overrides(job, *, scale, mass, friction):
    """The mesh job with the object overrides the command line gives (None: the file's)."""
    import dataclasses

    return dataclasses.replace(job, scale=scale, mass=mass, friction=friction)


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

    from drake_grasp.dataset.build_log import BUILD_LOG_NAME, append_result
    from drake_grasp.files import folder_lock, writable_folder
    from drake_grasp.pipeline import run_jobs
    from drake_grasp.pipeline.runner import check_no_conflicts

    # Everything that can be wrong with the input is found here, before any work.
    config = make_config(args)
    jobs = make_jobs(args)
    out = writable_folder(args.out, flag="--out")
    log_path = out / BUILD_LOG_NAME
    start = time.perf_counter()
    finished = []
    with folder_lock(out, what="drake-grasp build"):
        if not args.overwrite:
            check_no_conflicts(jobs, config)
        objects_bar = tqdm(
            total=len(jobs), desc="objects", unit="obj", disable=args.no_progress, file=sys.stderr
        )
        pairs_bar = tqdm(
            desc="pairs labelled", unit="pair", disable=args.no_progress, file=sys.stderr
        )
        with open(log_path, "a") as log:

            def on_result(result) -> None:
                objects_bar.update(1)
                append_result(log, result)
                finished.append(result)
                if result.status == "failed":
                    reason = for_command_line(result.reason)
                    tqdm.write(f"failed: {result.name}: {reason}", file=sys.stderr)

            try:
                results = run_jobs(
                    jobs,
                    config,
                    workers=args.workers,
                    ray_address=args.ray,
                    resume=args.resume,
                    overwrite=True,  # checked above, under the lock
                    on_result=on_result,
                    on_pairs=pairs_bar.update,
                )
            except KeyboardInterrupt:
                objects_bar.close()
                pairs_bar.close()
                done = sum(r.status in ("done", "skipped") for r in finished)
                raise KeyboardInterrupt(
                    f"{done} of {len(jobs)} objects finished, logged in {log_path}; "
                    "--resume continues"
                ) from None
        objects_bar.close()
        pairs_bar.close()
    elapsed = time.perf_counter() - start
    summary = summary_rows(results) | {
        "seconds": elapsed,
        "seconds_per_object": elapsed / max(1, len(results)),
        "failures": {r.name: for_command_line(r.reason) for r in results if r.status == "failed"},
        "log": str(log_path),
    }
    if args.json:
        print_json(summary)
    else:
        print_summary(results, summary, elapsed)
    return 1 if summary["failed"] else 0


def print_summary(results, summary: dict, elapsed: float) -> None:
    """The per-object table and the totals, as text."""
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
    print(f"log: {summary['log']}")
