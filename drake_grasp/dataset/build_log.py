"""The build log: one JSON line per object result, appended as the build goes.

``drake-grasp build`` appends each ``ObjectResult`` (status "done", "skipped" or "failed", the
reason, counts and timings) to ``<out>/build_log.jsonl`` as it arrives, so the log survives an
interrupted build; a resumed build appends again, and the last line of an object is its state.
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path
from typing import TextIO

BUILD_LOG_NAME = "build_log.jsonl"


def append_result(log: TextIO, result) -> None:
    """Appends one ``ObjectResult`` to an open log and flushes it."""
    log.write(json.dumps(dataclasses.asdict(result), sort_keys=True) + "\n")
    log.flush()


def read_build_log(folder: str | os.PathLike, *, status: str | None = None) -> dict[str, dict]:
    """Object name -> its last log entry, from ``folder/build_log.jsonl``; {} without a log.

    Args:
        folder: the build's output folder.
        status: only entries with this status ("done", "skipped", "failed"); None: any, so
            the entry is the object's present state.

    A line that is not JSON (cut by an interrupted build) is skipped.
    """
    path = Path(folder) / BUILD_LOG_NAME
    if not path.is_file():
        return {}
    last: dict[str, dict] = {}
    for line in path.read_text().splitlines():
        try:
            entry = json.loads(line)
        except json.JSONDecodeError:
            continue
        if isinstance(entry, dict) and "name" in entry and status in (None, entry.get("status")):
            last[str(entry["name"])] = entry
    return last
