"""Sampling in bounded chunks: chunk sizes, the seeds of further chunks, and the progress bar.

A generator runs its chains ``DEFAULT_CHUNK`` at a time so that memory is one chunk's whatever
n is, and shows a ``SamplingProgress`` bar on stderr that says up front what a large n costs.
"""

from __future__ import annotations

import math
import resource
import sys
import time

import numpy as np

DEFAULT_CHUNK = 256
"""Chains (grasps, or DAGDiff pairs) sampled at once: the bound on generate's memory.

Every chain holds its activations and gradients through each Langevin step, so memory grows
with the chains run together; running them in chunks of this many keeps it at one chunk's
whatever n is. 256 keeps a ``small`` model's chunk well under a gigabyte on the CPU while
still batching the network's work; ``chunk=`` (``--chunk``) trades memory for batching.
"""


def chunk_sizes(n: int, chunk: int) -> list[int]:
    """The sizes of the chunks of n chains run ``chunk`` at a time (the last one shorter)."""
    if chunk < 1:
        raise ValueError(f"chunk must be a positive integer, got {chunk}")
    return [min(chunk, n - start) for start in range(0, n, chunk)]


def derived_seed(seed: int, *keys: int) -> int:
    """A seed for a further chunk of a run with ``seed``, unlike any other run's.

    (``seed + 1`` would repeat the run with seed + 1.)
    """
    return int(np.random.SeedSequence([int(seed) % 2**64, *keys]).generate_state(1)[0])


class SamplingProgress:
    """A tqdm bar on stderr over the chains sampled; for n over one chunk, the cost up front.

    Before sampling it says how many chunks there will be (memory: one chunk's, whatever n);
    after the first chunk it says how long the rest will take at that pace and the peak memory
    so far. Disabled, it says nothing.

    Args:
        total: chains to sample. chunk: chains per chunk. unit: "grasp" or "pair".
        enabled: show anything at all.
    """

    def __init__(self, total: int, *, chunk: int, unit: str = "grasp", enabled: bool = True):
        from tqdm import tqdm

        self._write = tqdm.write
        self.enabled = enabled
        self.bar = tqdm(
            total=total, desc="generate", unit=unit, file=sys.stderr, disable=not enabled
        )
        self.chunk, self.unit, self.done = chunk, unit, 0
        self.started = time.monotonic()
        self.chunked = total > chunk
        if self.chunked:
            self.say(
                f"{total} {unit}s to sample, {chunk} at a time ({math.ceil(total / chunk)} "
                "chunks): memory stays at one chunk's, whatever n; the time is estimated after "
                "the first chunk"
            )

    def say(self, line: str) -> None:
        """Prints ``line`` on stderr above the bar (when enabled)."""
        if self.enabled:
            self._write(f"generate: {line}", file=sys.stderr)

    def __call__(self, count: int) -> None:
        """``count`` more chains are done."""
        first = self.done == 0
        self.done += count
        self.bar.update(count)
        left = self.bar.total - self.done
        if first and self.chunked and left > 0:
            elapsed = time.monotonic() - self.started
            peak_gb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20  # KiB on Linux
            self.say(
                f"the first {count} {self.unit}s took {elapsed:.0f} s: about "
                f"{_duration(elapsed / count * left)} for the other {left}; peak memory "
                f"{peak_gb:.1f} GB so far (it does not grow with n)"
            )

    def close(self) -> None:
        self.bar.close()


def _duration(seconds: float) -> str:
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 7200:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"
