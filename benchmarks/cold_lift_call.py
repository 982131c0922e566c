"""One cold ``dg.simulate_lift`` call, as a user's script makes it: a fresh process, nothing warm.

``bench_simulation.py`` runs this script in a new process for each cold measurement, so the
call pays everything a first call pays: the pool's start (spawned workers re-import this
script, whose top level imports only ``drake_grasp``, as a user's script would), the diagram
builds and the episodes. The time of loading the object and the poses is not counted.

Usage: python benchmarks/cold_lift_call.py POSES.npy (--source OBJECT.h5 | --library NAME
       [--object-seed 0] [--grippers LEFT RIGHT]) [--workers 2] [--seed 0] [--before]
Prints one JSON line: wall and CPU seconds of the call (this process and its workers) and the
episodes' reasons.
"""

import drake_grasp as dg


def main() -> None:
    import argparse
    import dataclasses
    import json
    import resource
    import time

    import numpy as np

    from drake_grasp.evaluation.sources import load_source
    from drake_grasp.simulation import LiftConfig, lift_worker_pool

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("poses", help=".npy file of (N, 2, 4, 4) pairs X_WG")
    where = parser.add_mutually_exclusive_group(required=True)
    where.add_argument("--source", help="data set file (.h5) of the object and grippers")
    where.add_argument("--library", help="library object name")
    parser.add_argument("--object-seed", type=int, default=0, help="of the library object")
    parser.add_argument("--grippers", nargs=2, default=["panda_hand", "robotiq_2f85"])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--before",
        action="store_true",
        help="the path before the speed-ups: no early stops, sampled output ports, a freshly "
        "opened pool, caller idle",
    )
    args = parser.parse_args()
    if args.source:
        source = load_source(args.source)
        obj, grippers = source.obj, source.gripper_names
    else:
        obj, grippers = dg.load_object(args.library, seed=args.object_seed), args.grippers
    X_WG = np.load(args.poses)
    scene = dg.GraspScene(obj, grippers=grippers)

    def cpu_seconds() -> float:
        own = resource.getrusage(resource.RUSAGE_SELF)
        workers = resource.getrusage(resource.RUSAGE_CHILDREN)  # the pool's, once reaped
        return own.ru_utime + own.ru_stime + workers.ru_utime + workers.ru_stime

    start, cpu = time.perf_counter(), cpu_seconds()
    if args.before:
        config = dataclasses.replace(LiftConfig(), stop_on_slip=False, stop_when_settled=False)
        config = config.with_plant(use_sampled_output_ports=True)
        with lift_worker_pool(args.workers) as pool:
            result = dg.simulate_lift(scene, X_WG, config=config, seed=args.seed, executor=pool)
    else:
        result = dg.simulate_lift(scene, X_WG, workers=args.workers, seed=args.seed)
    wall, cpu = time.perf_counter() - start, cpu_seconds() - cpu
    print(json.dumps({"wall_s": wall, "cpu_s": cpu, "reason": result.reason.tolist()}))


if __name__ == "__main__":
    main()
