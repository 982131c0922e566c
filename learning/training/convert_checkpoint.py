"""``python -m learning.training.convert_checkpoint OLD.pt NEW.pt``: an old checkpoint as data.

Checkpoints written before records were plain data hold numpy arrays and a ``TorchVersion``,
which ``torch.load(..., weights_only=True)`` refuses; ``learning.training.checkpoints`` then
refuses them unread. This converts one you trust (it is unpickled in full) once, every tensor
kept bit for bit and checked (``learning.training.checkpoints.convert_checkpoint``). NEW may be
OLD itself (written atomically). Exit status 0, or 2 with one line on stderr.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence


def main(argv: Sequence[str] | None = None) -> int:
    """Converts OLD to NEW; returns the exit status."""
    parser = argparse.ArgumentParser(
        prog="python -m learning.training.convert_checkpoint", description=__doc__.splitlines()[0]
    )
    parser.add_argument("old", help="the trusted checkpoint (unpickled in full)")
    parser.add_argument("new", help="the plain-data copy (may be OLD itself)")
    args = parser.parse_args(argv)
    from learning.training.checkpoints import convert_checkpoint, first_line

    try:
        out = convert_checkpoint(args.old, args.new)
    except Exception as error:  # one line, whatever unpickling the old file raised
        print(f"{parser.prog}: error: {args.old}: {first_line(error)}", file=sys.stderr)
        return 2
    print(f"{out}: plain data, every tensor equal to {args.old}'s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
