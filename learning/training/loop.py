"""The one training loop of every learner: checkpoints, resume, loss curves, distributed steps.

What a learner is (its config, data set, model, batch draw and losses) comes from its
``learning.registry.LearnerSpec``; the loop, the checkpoint record and loading are the same for
all of them (CGDF, SE(3)-DiF, DAGDiff, VCGS, the stability classifiers), and the record names
its learner (``"learner"``).

Every random draw of step k comes from generators seeded by (seed, k) (objects, grasps, noise,
dropout), and a checkpoint holds the model, the optimiser and the loss history, so a run killed
at any moment and resumed from its last checkpoint continues with the same losses as a run that
was never stopped (on the CPU, where torch's kernels are deterministic).

Under ``torchrun`` (environment variable WORLD_SIZE > 1, gloo or NCCL) the objects of each
step's global batch are split over the processes and their gradients are averaged with one
all-reduce per parameter after the backward pass: the reduction DistributedDataParallel performs,
written out because the denoising loss calls ``torch.autograd.grad`` inside the step, which
DDP's documentation excludes. Each object
slot of the global batch draws its data and noise from its own generator (seed, step, slot), so
the processes together compute exactly the one-process step (dropout masks aside: they come
from each process's own stream). Rank 0 alone writes checkpoints and plots.

A run folder is written by one run at a time (rank 0 holds ``drake_grasp.files.folder_lock``),
and a run never replaces another's checkpoint unless told to (``overwrite``). Ctrl-C (SIGINT,
one process) ends the step in progress, saves the checkpoint of the steps done, and raises
``TrainingInterrupted``; a second Ctrl-C stops at once. Checkpoints are plain data, read with
``weights_only=True`` (``learning.training.checkpoints``).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import platform
import signal
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import numpy as np
import torch

import drake_grasp
from drake_grasp.files import atomic_output, folder_lock, writable_folder
from learning.registry import LearnerSpec, learner_spec
from learning.training.checkpoints import (
    MODEL_VERSION,
    find_checkpoint,
    model_weights,
    read_checkpoint,
    save_checkpoint,
)
from learning.training.configs import (
    YAML_SUFFIXES,
    learning_rate_factor,
    update_dataclass,
    with_field_defaults,
    yaml_values,
)

CHECKPOINT_NAME = "checkpoint.pt"
CURVE_NAME = "loss_curve.png"


@dataclass
class TrainResult:
    """What a training run leaves behind.

    Attributes:
        checkpoint: the checkpoint file. steps: total steps done (resumed ones included).
        losses: (steps, L) the learner's losses of every step (``loss_names``, total first).
        seconds: wall-clock seconds of this invocation. dataset_hash: sha256 of the files.
        new_steps: the steps this invocation trained (0: a resumed run already at ``steps``,
            left as it was).
    """

    checkpoint: Path
    steps: int
    losses: np.ndarray
    seconds: float
    dataset_hash: str
    new_steps: int = 0


class TrainingInterrupted(KeyboardInterrupt):
    """Ctrl-C stopped a run after its checkpoint of the steps done was saved.

    Attributes:
        checkpoint: the saved checkpoint. step: the steps it holds. total: the steps asked
            (None: a ``minutes`` budget).
    """

    def __init__(self, checkpoint: Path, step: int, total: int | None) -> None:
        of = f" of {total}" if total is not None else ""
        super().__init__(f"checkpoint of step {step}{of} saved in {checkpoint}; resume it")
        self.checkpoint, self.step, self.total = checkpoint, step, total


def resolve_device(device: str) -> torch.device:
    """ "cpu", "cuda" or "auto" (cuda where available)."""
    if device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if device not in ("cpu", "cuda"):
        raise ValueError(f"--device must be cpu, cuda or auto, got {device!r}")
    if device == "cuda" and not torch.cuda.is_available():
        raise ValueError("--device cuda: no CUDA device is available; use --device cpu")
    return torch.device(device)


@contextlib.contextmanager
def _interrupt_after_step(enabled: bool):
    """Yields an event that the first SIGINT sets (instead of raising KeyboardInterrupt).

    The loop checks it between steps, so that the checkpoint it saves holds whole steps (a
    KeyboardInterrupt raised between ``optimiser.step()`` and the step count would save a model
    one step ahead of its record). The first SIGINT also restores the previous handler: a
    second one raises at once. Installed only where Python's own handler is (the main thread;
    not where SIGINT is ignored or handled by the caller) and ``enabled``.
    """
    interrupted = threading.Event()
    installable = (
        enabled
        and threading.current_thread() is threading.main_thread()
        and signal.getsignal(signal.SIGINT) is signal.default_int_handler
    )
    if not installable:
        yield interrupted
        return
    previous = signal.getsignal(signal.SIGINT)

    def on_sigint(signum, frame) -> None:
        interrupted.set()
        signal.signal(signal.SIGINT, previous)

    signal.signal(signal.SIGINT, on_sigint)
    try:
        yield interrupted
    finally:
        signal.signal(signal.SIGINT, previous)


def _plot_curve(path: Path, losses: np.ndarray, names: tuple[str, ...], title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axis = plt.subplots(figsize=(6, 3.5))
    steps = np.arange(1, len(losses) + 1)
    window = max(1, len(losses) // 50)
    for column, name in enumerate(names):
        values = losses[:, column]
        if window > 1:
            values = np.convolve(values, np.ones(window) / window, mode="valid")
        axis.plot(steps[: len(values)] + window - 1, values, label=name)
    if (losses > 0).all():
        axis.set_yscale("log")
    axis.set_xlabel("step")
    axis.set_ylabel(f"loss (mean of {window} steps)")
    axis.set_title(title)
    axis.legend()
    figure.tight_layout()
    with atomic_output(path) as temporary:
        figure.savefig(temporary, dpi=100)
    plt.close(figure)


class _Process(NamedTuple):
    """This process of a run: its rank, the world size (processes) and its device."""

    rank: int
    world: int
    device: torch.device


@contextlib.contextmanager
def _distributed(device: torch.device) -> Iterator[_Process]:
    """This process under torchrun, its process group torn down on the way out; (0, 1, device)
    otherwise.

    A process that exits with its gloo group still standing aborts about one time in six
    ("terminate called without an active exception": the group's threads are never joined),
    and torchrun then fails the run after its checkpoint was written. The ranks meet at a
    barrier first, so that none leaves while rank 0 still writes the checkpoint.
    """
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world == 1:
        yield _Process(0, 1, device)
        return
    started_here = not torch.distributed.is_initialized()
    if started_here:
        torch.distributed.init_process_group("nccl" if device.type == "cuda" else "gloo")
    if device.type == "cuda":
        device = torch.device("cuda", int(os.environ.get("LOCAL_RANK", "0")))
    finished = False
    try:
        yield _Process(torch.distributed.get_rank(), world, device)
        finished = True
    finally:
        if started_here:
            if finished:
                torch.distributed.barrier()
            torch.distributed.destroy_process_group()


def train(
    data: str | os.PathLike,
    *,
    out: str | os.PathLike,
    learner: str = "cgdf",
    config=None,
    overrides: dict | None = None,
    steps: int | None = None,
    minutes: float | None = None,
    resume: bool = False,
    overwrite: bool = False,
    seed: int = 0,
    device: str = "cpu",
    threads: int | None = None,
    progress: bool = True,
) -> TrainResult:
    """Trains a learner on a data set folder.

    Args:
        data: data set folder (``drake-grasp build``'s output) or a list of its files.
        out: run folder (``checkpoint.pt``, ``loss_curve.png``, ``config.json``), locked while
            the run writes it.
        learner: a name of ``learning.registry.LEARNERS`` ("cgdf", "se3dif", ...).
        config: preset name, YAML file or config of the learner (None: ``small``, or the
            checkpoint's when resuming).
        overrides: config fields set on top of ``config`` (nested mappings, as in a YAML file,
            e.g. ``{"labels": "da2"}``): how command-line flags reach the config.
        steps: total steps (resumed ones included). minutes: train for this long instead
            (one of the two; neither: 1000 steps).
        resume: continue from ``out``'s checkpoint (its config, data set and seed must match);
            a run already at ``steps`` is returned as it is (``new_steps`` 0), unread data
            and unwritten checkpoint.
        overwrite: replace a checkpoint already in ``out`` (without it, and without
            ``resume``, such a folder is refused).
        seed: of every draw. device: "cpu", "cuda" or "auto".
        threads: torch CPU threads, set for the process (None: a resumed run's own, else
            the count the process set, else ``learning.training.threads.default_threads()``, the
            free cores split over the run's processes; torch's own default oversubscribes a busy
            machine). Recorded as ``threads``.
        progress: tqdm bar on stderr with the loss and the time left.

    Returns:
        The run's ``TrainResult``.

    Raises:
        ValueError: both steps and minutes, or resume and overwrite; a resume whose
            checkpoint disagrees (naming what); an unknown learner, or a config that is not
            the learner's; a checkpoint that cannot be read (``CheckpointError``).
        FileNotFoundError: no data, or ``resume`` without a checkpoint.
        FileExistsError: ``out`` holds a checkpoint and neither ``resume`` nor ``overwrite``.
        drake_grasp.files.FolderInUseError: another run writes ``out``.
        TrainingInterrupted: Ctrl-C, after the checkpoint of the steps done was saved.
    """
    if steps is not None and minutes is not None:
        raise ValueError("give --steps or --minutes, not both")
    if resume and overwrite:
        raise ValueError("give --resume (continue the run) or --overwrite (replace it), not both")
    spec = learner_spec(learner)
    started = time.monotonic()
    out = Path(out)
    checkpoint_path = out / CHECKPOINT_NAME
    total_steps = steps if steps is not None else (None if minutes is not None else 1000)
    with contextlib.ExitStack() as held:
        process = held.enter_context(_distributed(resolve_device(device)))
        if process.rank == 0:  # the one writer of the folder
            writable_folder(out, flag="--out")
            held.enter_context(folder_lock(out, what=f"drake-grasp train {learner}"))
        # Checked under the lock: no other run can write a checkpoint between check and use.
        if not resume and not overwrite and checkpoint_path.exists():
            raise FileExistsError(
                f"--out {str(out)!r} already holds a run ({checkpoint_path}); --resume "
                "continues it, --overwrite replaces it, or choose another folder"
            )
        state = None
        if resume:
            state = _resumable_state(checkpoint_path, spec, config, overrides, seed)
            if total_steps is not None and int(state["step"]) >= total_steps:
                # Nothing to train: the run is left as it is, as build --resume skips a built
                # object (the command says so).
                return TrainResult(
                    checkpoint=checkpoint_path,
                    steps=int(state["step"]),
                    losses=np.array(state["losses"], float).reshape(-1, len(spec.loss_names)),
                    seconds=time.monotonic() - started,
                    dataset_hash=str(state["dataset_hash"]),
                    new_steps=0,
                )
        run = _start_run(
            spec,
            data,
            out,
            _requested_config(spec, config, overrides)
            if state is None
            else stored_config(spec, state),
            state,
            seed=seed,
            threads=threads,
            process=process,
            progress=progress,
        )
        first_step = run.done
        # --minutes counts training only: the first run's SDF cache may take a while to fill.
        deadline = time.monotonic() + 60 * minutes if minutes is not None else math.inf
        _train_steps(
            run, total_steps, deadline, progress=progress and process.rank == 0, minutes=minutes
        )
    return TrainResult(
        checkpoint=checkpoint_path,
        steps=run.done,
        losses=np.array(run.losses).reshape(-1, len(spec.loss_names)),
        seconds=time.monotonic() - started,
        dataset_hash=run.dataset.hash,
        new_steps=run.done - first_step,
    )


def _requested_config(spec: LearnerSpec, config, overrides: dict | None):
    """The config a fresh run asks for: ``config`` loaded by the learner, ``overrides`` on top,
    checked as one, so that a YAML file naming a head stage can take its backbone from
    ``--backbone`` and an override cannot make a config the learner refuses."""
    if not overrides:
        return spec.load_config(config)
    if isinstance(config, (str, os.PathLike)) and Path(config).suffix.lower() in YAML_SUFFIXES:
        return spec.config_from_dict(_merged(yaml_values(config), overrides))
    return spec.load_config(update_dataclass(spec.load_config(config), overrides, "overrides"))


def _merged(values: dict, overrides: dict) -> dict:
    """``values`` with ``overrides`` on top, nested mappings merged key by key."""
    out = dict(values)
    for key, value in overrides.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merged(out[key], value)
        else:
            out[key] = value
    return out


def stored_config(spec: LearnerSpec, state: dict):
    """A checkpoint's config, as the learner loads it: fields newer than the checkpoint take
    their dataclass defaults (the released values), not today's preset's
    (``learning.training.configs.with_field_defaults``)."""
    config_type = type(spec.config_from_dict({"preset": state["config"].get("preset", "tiny")}))
    values = with_field_defaults(state["config"], config_type)
    values["preset"] = state["config"].get("preset", values.get("preset"))
    return spec.load_config(spec.config_from_dict(values))


def _resumable_state(checkpoint_path: Path, spec: LearnerSpec, config, overrides, seed: int):
    """The record of the run ``--resume`` continues, checked against what this call asks.

    Raises:
        FileNotFoundError: no checkpoint. ValueError: a released checkpoint, another
            learner's run, another config or seed (naming the fix).
    """
    if not checkpoint_path.is_file():
        raise FileNotFoundError(f"--resume: no checkpoint {str(checkpoint_path)!r}")
    state = read_checkpoint(checkpoint_path)
    if "optimizer" not in state:
        raise ValueError(
            f"--resume: {checkpoint_path} is a released (weights-only) checkpoint; "
            "resume from the run folder's own checkpoint"
        )
    if checkpoint_learner(state) != spec.name:
        raise ValueError(
            f"--resume: {checkpoint_path} is a {checkpoint_learner(state)} run; resume "
            f"it with drake-grasp train {checkpoint_learner(state)}"
        )
    stored = stored_config(spec, state)
    if (config is not None or overrides) and (
        _requested_config(spec, config, overrides).to_dict() != stored.to_dict()
    ):
        raise ValueError(
            f"--resume: {checkpoint_path} was trained with config {stored.preset!r} "
            "and other values; resume with the same --config"
        )
    if int(state["seed"]) != seed:
        raise ValueError(f"--resume: the checkpoint's seed is {state['seed']}, not {seed}")
    return state


@dataclass
class _Run:
    """A run in training: what ``_save`` writes and ``_train_steps`` advances.

    Attributes:
        spec, cfg: the learner and its config. out, checkpoint_path: the run folder and file.
        dataset, model, optimiser: as built. trained: the parameters the optimiser moves.
        record_fields: the data set's record fields and the backbone lineage.
        seed, threads: of the run. process: this process (rank, world size, device).
        losses: one row per step. done: steps done. seconds_before: training seconds of the
            invocations before this one. loop_started: when this invocation's steps began
            (``time.monotonic``).
        ema: the parameters' moving average (``TrainConfig.ema_decay``), or None.
    """

    spec: LearnerSpec
    cfg: object
    out: Path
    checkpoint_path: Path
    dataset: object
    model: torch.nn.Module
    optimiser: torch.optim.Optimizer
    trained: list
    record_fields: dict
    seed: int
    process: _Process
    threads: int
    losses: list[list[float]]
    done: int
    seconds_before: float
    loop_started: float = field(default_factory=time.monotonic)
    ema: torch.optim.swa_utils.AveragedModel | None = None


def _start_run(
    spec: LearnerSpec,
    data,
    out: Path,
    cfg,
    state: dict | None,
    *,
    seed: int,
    threads: int | None,
    process: _Process,
    progress: bool,
) -> _Run:
    """The run's data set, model and optimiser, from ``state`` where it resumes one.

    Raises:
        ValueError: a data set that changed since ``state``; a batch that does not split over
            the processes. FileNotFoundError and the like: the backbone or the data.
    """
    from learning.training.threads import run_threads

    thread_count = run_threads(threads, recorded=state.get("threads") if state else None)
    torch.set_num_threads(thread_count)
    # A head stage's record says how the backbone it was trained on was trained, in turn;
    # read before the data set, so that a bad backbone file is found before any work.
    backbone_record = backbone_lineage(getattr(cfg, "backbone", ""))
    dataset = spec.make_dataset(
        data, cfg, split="train", seed=seed, progress=progress and process.rank == 0
    )
    checkpoint_path = out / CHECKPOINT_NAME
    if state is not None and state["dataset_hash"] != dataset.hash:
        raise ValueError(
            f"--resume: the data set changed since {checkpoint_path} (hash "
            f"{state['dataset_hash'][:12]} then, {dataset.hash[:12]} now)"
        )
    torch.manual_seed(seed)
    record_fields = spec.dataset_record(dataset)
    record_fields["backbone_record"] = backbone_record
    model = spec.build_model(cfg, record_fields)
    if state is None and spec.prepare_model is not None:
        spec.prepare_model(model, cfg)
    model = model.to(process.device)
    trained = (
        list(model.parameters())
        if spec.trainable_parameters is None
        else list(spec.trainable_parameters(model, cfg))
    )
    optimiser = (
        torch.optim.Adam(trained, lr=cfg.train.lr)
        if spec.make_optimiser is None
        else spec.make_optimiser(trained, cfg)
    )
    run = _Run(
        spec,
        cfg,
        out,
        checkpoint_path,
        dataset,
        model,
        optimiser,
        trained,
        record_fields,
        seed,
        process,
        thread_count,
        losses=[],
        done=0,
        seconds_before=0.0,
    )
    if state is not None:
        run.seconds_before = float(state.get("train_seconds", 0.0))
        model.load_state_dict(state["model"])
        optimiser.load_state_dict(state["optimizer"])
        run.losses = [[float(v) for v in row] for row in state["losses"]]
        run.done = int(state["step"])
    if cfg.train.ema_decay > 0:
        run.ema = _moving_average(model, cfg.train.ema_decay, state)
    if cfg.train.objects_per_batch % process.world:
        raise ValueError(
            f"train.objects_per_batch = {cfg.train.objects_per_batch} does not split over "
            f"{process.world} processes; choose a multiple of {process.world}"
        )
    if process.world > 1:
        for tensor in model.state_dict().values():
            torch.distributed.broadcast(tensor, 0)
    return run


def _moving_average(model: torch.nn.Module, decay: float, state: dict | None):
    """The parameters' EMA (torch's ``AveragedModel``), resumed from ``state``'s where it has
    one. Buffers are not averaged: the checkpoint keeps the model's own."""
    from torch.optim.swa_utils import AveragedModel, get_ema_multi_avg_fn

    ema = AveragedModel(model, multi_avg_fn=get_ema_multi_avg_fn(decay))
    if state is not None and "ema_parameters" in state:
        parameters = dict(ema.module.named_parameters())
        with torch.no_grad():
            for name, value in state["ema_parameters"].items():
                parameters[name].copy_(value)
        ema.n_averaged.fill_(int(state["ema_updates"]))
    return ema


def _save(run: _Run, final: bool) -> None:
    """Writes the run's checkpoint (atomically), ``config.json`` and the loss curve (rank 0)."""
    if run.process.rank != 0:
        return
    record = {
        **run.record_fields,
        "model": run.model.state_dict(),
        "optimizer": run.optimiser.state_dict(),
        "step": run.done,
        "losses": run.losses,
        "loss_names": list(run.spec.loss_names),
        "config": run.cfg.to_dict(),
        "dataset_hash": run.dataset.hash,
        "dataset_files": [o.path.name for o in run.dataset.objects],
        "code_version": drake_grasp.__version__,
        "model_version": MODEL_VERSION,
        "learner": run.spec.name,
        "torch_version": str(torch.__version__),
        "seed": run.seed,
        "world_size": run.process.world,
        "threads": run.threads,
        "train_seconds": run.seconds_before + time.monotonic() - run.loop_started,
        "machine": machine_description(run.process.device),
        "final": final,
    }
    if run.ema is not None:
        record["ema_parameters"] = {
            name: value.detach().clone() for name, value in run.ema.module.named_parameters()
        }
        record["ema_updates"] = int(run.ema.n_averaged)
    save_checkpoint(run.checkpoint_path, record)
    with atomic_output(run.out / "config.json") as temporary:
        temporary.write_text(json.dumps(run.cfg.to_dict(), indent=2, sort_keys=True))
    if run.losses:
        _plot_curve(
            run.out / CURVE_NAME,
            np.array(run.losses),
            run.spec.loss_names,
            f"{run.spec.display_name} {run.cfg.preset}, {run.done} steps",
        )


def _train_step(run: _Run, slots: np.ndarray) -> list[float]:
    """One optimiser step on this process's slots of the global batch; the step's losses
    (averaged over the processes)."""
    spec, cfg, device = run.spec, run.cfg, run.process.device
    batch = {
        k: v.to(device)
        for k, v in spec.draw_step(run.dataset, cfg, run.seed, run.done, slots).items()
    }
    generator_seed = np.random.default_rng([run.seed, run.done, 2**31]).integers(2**62)
    torch.manual_seed(int(generator_seed) + run.process.rank)
    step_values = spec.step_losses(run.model, batch, cfg)
    run.optimiser.zero_grad(set_to_none=True)
    step_values[0].backward()
    if run.process.world > 1:
        for parameter in run.trained:
            if parameter.grad is None:
                parameter.grad = torch.zeros_like(parameter)
            torch.distributed.all_reduce(parameter.grad)
            parameter.grad /= run.process.world
    if cfg.train.grad_clip > 0:
        torch.nn.utils.clip_grad_norm_(run.trained, cfg.train.grad_clip)
    factor = learning_rate_factor(cfg.train, run.done)
    for group in run.optimiser.param_groups:
        group["lr"] = group.setdefault("initial_lr", group["lr"]) * factor
    run.optimiser.step()
    if run.ema is not None:
        run.ema.update_parameters(run.model)
    row = torch.stack([value.detach().float() for value in step_values])
    if run.process.world > 1:
        torch.distributed.all_reduce(row)
        row = row / run.process.world
    return [float(v) for v in row.cpu()]


def _train_steps(
    run: _Run, total_steps: int | None, deadline: float, *, progress: bool, minutes: float | None
) -> None:
    """Steps until ``total_steps`` or ``deadline``, checkpointing on the way and at the end.

    Raises:
        TrainingInterrupted: Ctrl-C, after the checkpoint of the steps done was saved.
    """
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(
            total=total_steps,
            initial=run.done,
            desc=f"train {run.spec.name}",
            file=sys.stderr,
            unit="step",
        )
    last_save = run.loop_started = time.monotonic()
    run.model.train()
    # This process's object slots of every step's global batch.
    slots = np.arange(run.cfg.train.objects_per_batch)[run.process.rank :: run.process.world]
    every = run.cfg.train.checkpoint_steps
    # Under torchrun the processes would have to agree on where to stop: Ctrl-C is plain.
    with _interrupt_after_step(run.process.world == 1) as interrupted:
        while (
            (total_steps is None or run.done < total_steps)
            and time.monotonic() < deadline
            and not interrupted.is_set()
        ):
            run.losses.append(_train_step(run, slots))
            run.done += 1
            if bar is not None:
                bar.update(1)
                postfix = {"loss": f"{run.losses[-1][0]:.4f}"}
                if minutes is not None:
                    postfix["left"] = f"{max(0.0, deadline - time.monotonic()) / 60:.1f} min"
                bar.set_postfix(postfix, refresh=False)
            if time.monotonic() - last_save >= 60 * run.cfg.train.checkpoint_minutes or (
                every > 0 and run.done % every == 0
            ):
                _save(run, final=False)
                last_save = time.monotonic()
        if interrupted.is_set():
            if bar is not None:
                bar.close()
            _save(run, final=False)
            raise TrainingInterrupted(run.checkpoint_path, run.done, total_steps)
    _save(run, final=True)
    if bar is not None:
        bar.close()


def machine_description(device: torch.device) -> str:
    """Where a run trained, for the record: CPU count, torch threads, or the GPU's name."""
    if device.type == "cuda":
        return f"{torch.cuda.get_device_name(device)} (CUDA {torch.version.cuda})"
    return (
        f"{platform.machine()} CPU, {os.cpu_count()} cores, {torch.get_num_threads()} torch "
        f"thread(s), {platform.system()}"
    )


def backbone_lineage(backbone: str) -> dict | None:
    """How a backbone checkpoint was trained, for the record of a run built on it.

    Args:
        backbone: the checkpoint's path as the config names it (absolute, relative to the
            working folder or to the repository), or "" (none).

    Returns:
        None for "" or a file that is not there; else its path, sha256, learner, steps,
        training seconds and machine, data set hash, the mean of its last 200 loss rows, and
        the lineage of its own backbone (``backbone_record``).
    """
    if not backbone:
        return None
    path = find_checkpoint(backbone)
    if path is None:
        return None
    from drake_grasp.evaluation.cache_keys import file_digest

    state = read_checkpoint(path)
    losses = np.asarray(state.get("losses", []), float).reshape(len(state.get("losses", [])), -1)
    return {
        "path": str(backbone),
        "sha256": file_digest(path),
        "learner": checkpoint_learner(state),
        "step": int(state["step"]),
        "train_seconds": float(state.get("train_seconds", float("nan"))),
        "machine": state.get("machine", ""),
        "dataset_hash": state.get("dataset_hash", ""),
        "loss_names": list(state.get("loss_names", ["total", "denoising", "SDF"])),
        "final_losses": losses[-200:].mean(0).tolist() if len(losses) else [],
        "backbone_record": state.get("backbone_record")
        or backbone_lineage(state["config"].get("backbone", "")),
    }


def release_checkpoint(
    path: str | os.PathLike,
    out: str | os.PathLike,
    *,
    command: str = "",
    sampler: dict | None = None,
) -> Path:
    """Writes a checkpoint's weights-only copy to ship: no optimiser state, so it cannot resume.

    Args:
        path: a ``drake-grasp train`` checkpoint, or a released one (re-released: its
            ``released_from`` and ``command`` are kept unless ``command`` is given).
        out: the released file (written atomically).
        command: the training command line, stored for the record.
        sampler: config ``sampler`` fields to set in the released record: how the weights are
            sampled, chosen after training (on training objects), not how they were trained.
            Recorded as ``sampler_set_at_release`` (merged over an earlier release's).

    Returns:
        ``out``. Its record keeps the config, the loss history, the step count, the data set
        hash and files, the training seconds and machine, how its backbone was trained
        (``backbone_record``, for head stages), and adds ``released_from`` and ``command``.

    Raises:
        ValueError: a ``sampler`` field the learner's sampler config does not have, or a value
            it refuses (the config loader's message).
    """
    state = read_checkpoint(Path(path))
    released_before = "released_from" in state
    state.pop("optimizer", None)
    # Shipped weights are the ones generation reads; without the optimiser there is no resume.
    state["model"] = model_weights(state)
    state.pop("ema_parameters", None)
    if not state.get("backbone_record"):
        # Records written before the field: the backbone is read where the config names it.
        state["backbone_record"] = backbone_lineage(state["config"].get("backbone", ""))
    state["losses"] = np.asarray(state["losses"], np.float32)
    if not released_before:
        state["released_from"] = Path(path).name
    if command or not released_before:
        state["command"] = command
    if sampler:
        stored = state["config"].get("sampler", {})
        state["config"] = {**state["config"], "sampler": {**stored, **sampler}}
        # The config loader refuses an unknown field or a value the sampler rejects, naming it.
        learner_spec(checkpoint_learner(state)).config_from_dict(state["config"])
        state["sampler_set_at_release"] = {**state.get("sampler_set_at_release", {}), **sampler}
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    save_checkpoint(out, state)
    return out


def checkpoint_learner(state: dict) -> str:
    """The learner a checkpoint record is of ("cgdf" for records older than the field)."""
    return str(state.get("learner", "cgdf"))


def load_checkpoint(path: str | os.PathLike, *, device: str = "cpu", learner: str | None = None):
    """(model in eval mode, config, checkpoint record) of a checkpoint file of any learner.

    The record's learner is ``checkpoint_learner(record)``.

    Args:
        path: the checkpoint. device: where the model goes.
        learner: the learner the checkpoint must be of (None: any).

    Raises:
        FileNotFoundError: no such file.
        ValueError: a checkpoint of another learner than ``learner`` (naming both).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint {str(path)!r} does not exist")
    state = read_checkpoint(path)
    found = checkpoint_learner(state)
    if learner is not None and found != learner:
        raise ValueError(
            f"checkpoint {str(path)!r} is a {found} checkpoint, not {learner}; train one with "
            f"drake-grasp train {learner}"
        )
    spec = learner_spec(found)
    cfg = stored_config(spec, state)
    model = spec.build_model(cfg, state)
    model.load_state_dict(model_weights(state))
    model.to(resolve_device(device)).eval()
    return model, cfg, state
