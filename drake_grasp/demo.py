"""The README's main job: a labelled dual-arm data set of a few embedded objects, and its report.

Steps, on library objects built into the package (no download) and two different grippers
(Franka hand left, Robotiq 2F-85 right):

1. build: sample antipodal single-arm grasps on each object (exact contact queries on the true
   mesh in the Drake scene), pair them, label every pair with the force-closure SOCP (preset
   ``physical``: each object's own mass and friction, each gripper's grip force) and write one
   HDF5 file per object (``drake-grasp build``);
2. report: lift a subset of the labelled pairs in the Drake simulation (hydroelastic contact),
   score thesis Table 4.3's three pairings (random, farthest, force-closure selected) for FCE,
   GSR and GCR, and write the stability plots, tables, pictures and Meshcat recordings into one
   folder with an index page (``drake-grasp report``).

It prints where the report is and its headline numbers.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from drake_grasp.pipeline.build_object import ObjectResult
    from drake_grasp.reporting import Report, ReportConfig

DEMO_OBJECTS = ("bucket", "crate", "stool")
DEMO_GRIPPERS = ("panda_hand", "robotiq_2f85")


@dataclass(frozen=True)
class DemoResult:
    """What the demo built and wrote.

    Attributes:
        builds: one result per object of the data set build.
        dataset_dir: the data set folder (one HDF5 file per object).
        report: the report (``report.index_html`` is the page to open).
        seconds: wall time of the whole demo, s.
    """

    builds: list[ObjectResult]
    dataset_dir: Path
    report: Report
    seconds: float


def run_demo(
    out_dir: str | Path,
    *,
    objects: tuple[str, ...] = DEMO_OBJECTS,
    grippers: tuple[str, str] = DEMO_GRIPPERS,
    singles: int = 120,
    report_config: ReportConfig | None = None,
    seed: int = 0,
    workers: int | None = None,
    overwrite: bool = False,
) -> DemoResult:
    """Builds a data set of ``objects`` into ``out_dir/dataset`` and its report into
    ``out_dir/report``.

    Args:
        out_dir: output folder (created).
        objects: library objects (seed 0 of each).
        grippers: (left, right) gripper names; they may differ.
        singles: single-arm grasps sampled per gripper and object.
        report_config: what the report measures; by default a small subset (12 lifted pairs
            per object, 6 per Table 4.3 pairing) so the demo takes a few minutes on 2 cores.
        seed: seed of the build and the report.
        workers: processes for the build and the simulation (None: one per core).
        overwrite: replace data set files of ``out_dir`` built with other settings (otherwise
            the demo refuses before any work).

    Raises:
        FileExistsError: without ``overwrite``, a data set file was built with other settings.
        RuntimeError: no object could be built.
    """
    # Imported here: the command line reads this module's defaults at start-up.
    from drake_grasp.pipeline import BuildConfig, LabelConfig, library_jobs, run_jobs
    from drake_grasp.reporting import ReportConfig, print_headline, write_report
    from drake_grasp.sampling import SamplingConfig

    start = time.perf_counter()
    out = Path(out_dir)
    dataset_dir = out / "dataset"
    config = BuildConfig(
        grippers=grippers,
        sampling=SamplingConfig(num_grasps=singles),
        labels=LabelConfig(preset="physical", max_passing=500),
        seed=seed,
    )
    print(
        f"1/2 build: {', '.join(objects)} with {grippers[0]} + {grippers[1]}, {singles} "
        f"single-arm grasps per gripper -> {dataset_dir}"
    )

    def on_result(result: ObjectResult) -> None:
        if result.status == "failed":
            print(f"  {result.name}: failed: {result.reason}")
            return
        print(
            f"  {result.name}: {result.status}, {result.num_pairs:,} pairs labelled, "
            f"{result.num_passing:,} in force closure"
        )

    builds = run_jobs(
        library_jobs(list(objects), [0], dataset_dir),
        config,
        workers=workers or os.cpu_count() or 1,
        resume=True,
        overwrite=overwrite,
        on_result=on_result,
    )
    if not any(r.status in ("done", "skipped") for r in builds):
        raise RuntimeError("the demo could not build any object; see the reasons above")
    print(f"2/2 report -> {out / 'report'}")
    report_config = report_config or ReportConfig(
        sim_pairs=12, table_pairs=100, table_sim_pairs=6, html_pairs=2, seed=seed, workers=workers
    )
    report = write_report(dataset_dir, out / "report", report_config, progress=_indented)
    seconds = time.perf_counter() - start
    print_headline(report)
    print(f"demo finished in {seconds:.0f} s")
    return DemoResult(builds, dataset_dir, report, seconds)


def _indented(line: str) -> None:
    print(f"  {line}")
