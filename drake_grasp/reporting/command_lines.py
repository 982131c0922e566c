"""Command lines as a committed page gives them: paths relative to the repository, or named.

A page written into the repository (``analysis/NAME/README.md``) records the command that made
it. The machine's own folders mean nothing to a reader: a path inside the repository is
written relative to its root, and one outside it (the data set folder, a training run) as a
shell variable named after its flag, ``--data /srv/exp/cgdf`` as ``--data $DATA``, which the
page then names with what it stands for.
"""

from __future__ import annotations

import os
import shlex
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["CommandLine", "analysis_folder", "command_line", "shown_path"]


def analysis_folder(name: str | os.PathLike, root: str | os.PathLike) -> Path:
    """An analysis script's ``--out``: ``root/analysis/NAME`` for a bare name, the path itself
    otherwise."""
    path = Path(name)
    return path if len(path.parts) > 1 or path.is_absolute() else Path(root) / "analysis" / path


def shown_path(path: str | os.PathLike, root: str | os.PathLike) -> str:
    """``path`` relative to ``root`` when inside it; as given otherwise."""
    resolved, root = Path(path).resolve(), Path(root).resolve()
    return str(resolved.relative_to(root)) if resolved.is_relative_to(root) else str(path)


@dataclass(frozen=True)
class CommandLine:
    """A command as a committed page shows it.

    Attributes:
        text: the command, shell-quoted, with the variables unquoted (``$DATA``).
        variables: variable name -> what it stands for, in order of appearance.
        shown: each path argument as given -> how the page shows it (relative, or ``$NAME``).
    """

    text: str
    variables: dict[str, str] = field(default_factory=dict)
    shown: dict[str, str] = field(default_factory=dict)

    def variables_line(self) -> str:
        """ "Paths outside the repository: `$DATA`, the ... ." ("" without variables)."""
        if not self.variables:
            return ""
        by_meaning: dict[str, list[str]] = {}
        for name, what in self.variables.items():
            by_meaning.setdefault(what, []).append(f"`${name}`")
        named = "; ".join(f"{', '.join(names)}: {what}" for what, names in by_meaning.items())
        return f"Paths outside the repository: {named}."


def _variable(flag: str) -> str:
    return flag.lstrip("-").replace("-", "_").upper() or "PATH"


def command_line(
    program: str,
    argv: Sequence[str],
    *,
    root: str | os.PathLike,
    positional: str = "DATA",
    described: Mapping[str, str] | None = None,
) -> CommandLine:
    """``program`` and its arguments, every absolute path shown by ``shown_path``, those
    outside ``root`` as a variable named after their flag (``--dagdiff-ckpt`` ->
    ``DAGDIFF_CKPT``; ``positional`` before any flag; ``CKPT_1``, ``CKPT_2``, ... when one
    flag takes several).

    Args:
        program: e.g. "python analysis/cgdf_held_out.py".
        argv: the arguments as given.
        root: the repository's root.
        positional: the variable of a path given before any flag.
        described: variable -> what it stands for ("a path outside the repository" if absent).
    """
    described = dict(described or {})
    root = Path(root).resolve()
    flags, current = [], positional
    for token in argv:
        name, sep, value = token.partition("=")
        if token.startswith("-"):
            current = _variable(name)
            flags.append((token, current if sep else None, value if sep else None))
        elif sep and Path(value).is_absolute() and not Path(token).is_absolute():
            flags.append((token, current, value))  # NAME=PATH (``--protocol shake=FILE``)
        else:
            flags.append((token, current, token))
    outside: dict[str, list[str]] = {}
    for _, flag, value in flags:
        if value and Path(value).is_absolute() and not Path(value).resolve().is_relative_to(root):
            outside.setdefault(flag, []).append(value)
    named, variables = {}, {}
    for flag, values in outside.items():
        distinct = list(dict.fromkeys(values))
        for k, value in enumerate(distinct):
            name = flag if len(distinct) == 1 else f"{flag}_{k + 1}"
            named[flag, value] = f"${name}"
            variables[name] = described.get(name, "a path outside the repository")
    words, shown = [], {}
    for token, flag, value in flags:
        if not value or not Path(value).is_absolute():
            words.append(shlex.quote(token))
            continue
        prefix = token[: len(token) - len(value)]  # "--data=", "shake=" or ""
        if (flag, value) in named:  # a variable: left unquoted, so that the shell expands it
            shown.setdefault(value, named[flag, value])
            words.append((shlex.quote(prefix) if prefix else "") + named[flag, value])
        else:
            shown.setdefault(value, shown_path(value, root))
            words.append(shlex.quote(prefix + shown_path(value, root)))
    return CommandLine(" ".join([program, *words]), variables, shown)
