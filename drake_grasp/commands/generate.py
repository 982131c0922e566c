"""``drake-grasp generate cgdf|se3dif [--ckpt CKPT] --object NAME --n N --out F.h5``: sample.

The checkpoint must be of the learner named (``drake-grasp train cgdf`` or ``se3dif``).

The object is a library object (``--object NAME [--seed S]``), a mesh (``--mesh M [--scale
K]``) or a bare point cloud (``--points CLOUD.npy``, (P, 3) in m; the evaluator then needs
``--mesh``). ``--target-region R`` samples with part guidance on a region: "x,y,z" (the nearest
cloud points, 100 by default), "x,y,z,r" (a ball), "box:x0,y0,z0,x1,y1,z1", or a file of (K, 3)
points, in metres in the object's frame. ``--pairs`` adds dual-arm pairs by the farthest-region
heuristic; with ``--target-region`` given twice, one region per arm, N grasps are sampled on each
and paired across the two. The output is a generated-grasps file that ``drake-grasp evaluate
FILE`` scores. ``generate dagdiff --ckpt CKPT ... [--gripper LEFT RIGHT]`` samples the pairs
directly (chapter 5; ``--no-fc-guidance`` and ``--no-collision-guidance`` are its ablations).
``generate vcgs --ckpt CKPT ... [--target-region R [--target-region R2]] [--pairs]`` conditions
the VCGS VAE on the region's mask (``learning.vcgs.generate``). A single-arm checkpoint
(cgdf, se3dif, vcgs) learnt one gripper: ``--gripper`` must name it (or be left out).

Checked before any sampling, each a one-line error with exit status 2: the output (an existing
file needs ``--overwrite``; a folder or an unwritable place is refused), the cloud of
``--points`` (readable, (P, 3), finite, in metres, enough points), the gripper, and the target
regions (finite, on the object). Sampling runs in chunks (``--chunk``) with a progress bar on
stderr; with ``--pairs``, fewer pairs than asked are said on stderr and in the file's meta.
With ``--object`` or ``--mesh`` the samples are checked by Drake: the learner oversamples in
rounds and only the singles and pairs the evaluator's query calls closing and collision-free
are written, the best n (``learning.generation.checked``; fewer at the cap are said on stderr
and in the file's meta); ``--raw`` writes them unchecked (after the learner's own selection),
and with ``--points`` alone nothing can be checked (said on stderr and in the meta). torch is
imported only when the command runs.
"""

from __future__ import annotations

import argparse
import inspect
import sys

from drake_grasp.commands.common import (
    add_torch_options,
    import_learning,
    positive_float,
    positive_int,
)

# ``learning.dagdiff.config.SAMPLER_PRECISIONS``, spelled out: torch is imported only when the
# command runs (tests/test_cli_generate_checks.py holds the two equal).
SAMPLER_PRECISIONS = ("float32", "bfloat16")


def register(subparsers) -> None:
    # The registry's names only: no spec, model or torch is imported before the command runs.
    from learning.registry import learner_names

    generate = subparsers.add_parser(
        "generate",
        help="sample grasps (and pairs) with a trained learner, written as a grasp file",
        description=__doc__.splitlines()[0],
    )
    generate.add_argument("model", choices=learner_names(), help="the learner")
    generate.add_argument(
        "--ckpt",
        help="checkpoint (drake-grasp train, of the same learner); default: the learner's small "
        "checkpoint shipped with the package",
    )
    source = generate.add_mutually_exclusive_group(required=True)
    source.add_argument("--object", help="library object name")
    source.add_argument("--mesh", help="object mesh file")
    source.add_argument("--points", help=".npy file of a (P, 3) object cloud, m")
    generate.add_argument("--seed", type=int, default=0, help="library object's seed")
    generate.add_argument("--scale", type=positive_float, help="mesh scale (0.001 for mm files)")
    generate.add_argument("--n", type=positive_int, required=True, help="grasps (or pairs)")
    generate.add_argument(
        "--target-region",
        metavar="R",
        action="append",
        help="part-guided sampling region; give it twice (with --pairs) for one region per arm",
    )
    generate.add_argument(
        "--region-mode",
        choices=("guided", "filter"),
        default="guided",
        help="with --target-region: part-guided diffusion, or sample on the whole object and "
        "keep the grasps within 6 cm of the region (the sample-efficiency baseline)",
    )
    generate.add_argument("--pairs", action="store_true", help="also form dual-arm pairs")
    generate.add_argument("--sample-seed", type=int, default=0, help="cloud and sampler seed")
    generate.add_argument(
        "--gripper",
        nargs=2,
        metavar=("LEFT", "RIGHT"),
        help="the pair's grippers (default: the checkpoint's); dagdiff moves other grippers' "
        "query points, the single-arm learners accept only the gripper they were trained for",
    )
    generate.add_argument(
        "--no-fc-guidance", action="store_true", help="dagdiff: sample without the FC head"
    )
    generate.add_argument(
        "--no-collision-guidance",
        action="store_true",
        help="dagdiff: sample without collision refinement (the ablation)",
    )
    generate.add_argument(
        "--precision",
        choices=SAMPLER_PRECISIONS,
        help="dagdiff: the arithmetic of the sampler's networks (default: the checkpoint's, "
        "float32 in the shipped file); bfloat16 about halves the sampling time on a CPU with "
        "AVX-512 BF16, the poses and the selection staying float32 (benchmarks/RESULTS.md)",
    )
    add_torch_options(generate)
    generate.add_argument(
        "--chunk",
        type=positive_int,
        help="chains sampled at once (default: learning.generation.chunks.DEFAULT_CHUNK); memory "
        "grows with it, not with --n",
    )
    generate.add_argument(
        "--raw",
        action="store_true",
        help="write the learner's samples unchecked, after its own selection (energy filter; "
        "DAGDiff: FC-head ranking); default: with --object or --mesh, keep "
        "only those Drake's query (the evaluator's) calls closing and collision-free, "
        "oversampling in rounds (--points: nothing can be checked, said on stderr)",
    )
    generate.add_argument("--no-progress", action="store_true", help="no progress output")
    generate.add_argument("--out", required=True, help="generated-grasps file (.h5)")
    generate.add_argument("--overwrite", action="store_true", help="replace an existing --out file")
    generate.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    if args.scale is not None and args.mesh is None:
        raise ValueError("--scale applies to --mesh only")
    from drake_grasp.files import writable_file

    writable_file(args.out, flag="--out")  # before torch; --overwrite once the checkpoint is read
    import_learning(args)
    from learning.generation.chunks import DEFAULT_CHUNK
    from learning.registry import learner_spec, learners_of_kind

    spec = learner_spec(args.model)
    if spec.generate is None:
        raise ValueError(
            f"{args.model} does not generate grasps (a {spec.kind}); generate with one of "
            f"{', '.join(learners_of_kind('single-arm', 'dual-arm'))}"
        )
    options = _learner_options(args, spec)
    result = spec.generate(
        args.ckpt,
        n=args.n,
        out=args.out,
        object=args.object,
        object_seed=args.seed,
        mesh=args.mesh,
        scale=args.scale,
        points=args.points,
        seed=args.sample_seed,
        device=args.device,
        chunk=DEFAULT_CHUNK if args.chunk is None else args.chunk,
        progress=not args.no_progress,
        overwrite=args.overwrite,
        grippers=args.gripper,
        raw=args.raw,
        **options,
    )
    if result.note is not None:
        print(f"drake-grasp: generate: {result.note}", file=sys.stderr)
    if result.shortfall is not None:
        print(f"drake-grasp: generate: {result.shortfall}", file=sys.stderr)
    checked = ", checked by Drake" if result.checked else ""
    if spec.kind == "dual-arm":
        print(f"{len(result.pairs)} pairs{checked} -> {result.path}", file=sys.stderr)
        return 0
    pairs = "" if result.pairs is None else f", {len(result.pairs)} pairs"
    print(f"{len(result.singles)} grasps{pairs}{checked} -> {result.path}", file=sys.stderr)
    return 0


def _learner_options(args: argparse.Namespace, spec) -> dict:
    """The learner's own options of the command line, refusing those it has no use for.

    A dual-arm learner (DAGDiff) samples pairs directly (no regions, no pairing heuristic) and
    alone has guidance heads to switch off; VCGS conditions on the region itself (no
    --region-mode). (The gripper is checked against the checkpoint, once it is read.)
    """
    if spec.kind == "dual-arm":
        if args.target_region or args.pairs or args.region_mode != "guided":
            raise ValueError(
                f"{spec.name} generates pairs directly: drop --target-region, --region-mode, "
                "--pairs"
            )
        return {
            "fc_guidance": False if args.no_fc_guidance else None,
            "collision_guidance": False if args.no_collision_guidance else None,
            "precision": args.precision,
        }
    if args.no_fc_guidance or args.no_collision_guidance or args.precision:
        raise ValueError(
            "--no-fc-guidance, --no-collision-guidance and --precision are a dual-arm learner's"
        )
    options = {"target_region": args.target_region, "pairs": args.pairs}
    if "region_mode" in inspect.signature(spec.generate).parameters:
        options["region_mode"] = args.region_mode
    elif args.region_mode != "guided":
        raise ValueError(f"{spec.name} conditions on the region itself: drop --region-mode")
    return options
