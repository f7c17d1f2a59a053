"""``tune``'s evaluations kept as they are made, so that an interrupted tune resumes.

Every trial a tune runs (one gain set at one initial angle) is appended to a checkpoint file,
one JSON line each, keyed by what decides its result: the parameters, the robot and the
trial. ``tune --resume`` reads the file back: CMA-ES with the same seed asks for the same
gain sets again, and those already run are answered from the file, so the resumed tune
ends with the result the uninterrupted one would have had. Every result, fresh or read
back, goes through the same JSON round trip, so both are the same to the bit.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from biobalance.config.errors import InputError

__all__ = ["Checkpoint", "active", "checkpoint_path", "checkpointing"]

_ACTIVE: list[Checkpoint] = []


def checkpoint_path(out: Path) -> Path:
    """Where a tune into ``out`` keeps its evaluations: beside the folder (which is only
    written once the tune is done), ``<parent>/.<name>.tune-checkpoint.jsonl``.

    Parameters
    ----------
    out : Path
        The tune's output folder.

    Returns
    -------
    Path
        The checkpoint file.
    """
    out = out.absolute()
    return out.parent / f".{out.name}.tune-checkpoint.jsonl"


class Checkpoint:
    """The evaluations of one tune, on disk as they are made.

    Parameters
    ----------
    path : Path
        The file (:func:`checkpoint_path`).
    resume : bool
        Read the evaluations an earlier, interrupted tune left there; False: start over
        (an old file is replaced).

    Attributes
    ----------
    best : dict or None
        The best gain set so far (the tune's row), for the line an interrupt prints.
    resumed : int
        Trials read back from the file.
    """

    def __init__(self, path: Path, resume: bool) -> None:
        self.path = path
        self.done: dict[str, Any] = {}
        self.best: dict | None = None
        if resume and path.exists():
            try:
                lines = path.read_bytes().decode("utf-8").splitlines()
            except (OSError, UnicodeDecodeError) as exc:
                raise InputError(f"{path}: cannot read the tune's checkpoint ({exc})") from None
            for line in lines:
                try:
                    rec = json.loads(line)
                    self.done[rec["key"]] = rec["summary"]
                except (ValueError, KeyError, TypeError):
                    continue  # a line cut short by the interrupt: that trial runs again
        elif path.exists():
            path.unlink()
        self.resumed = len(self.done)

    @staticmethod
    def key(base: Any, robot: Any, trial: Any) -> str:
        """What decides one trial's result, hashed.

        Parameters
        ----------
        base : Params
            The parameters.
        robot : Robot
            The robot (its file's hash).
        trial : dict
            The trial (its updates).

        Returns
        -------
        str
            A sha256 hex digest.
        """
        text = json.dumps(
            [base.model_dump(mode="json"), getattr(robot, "sha256", None), trial],
            sort_keys=True,
            default=repr,
        )
        return hashlib.sha256(text.encode()).hexdigest()

    def get(self, key: str) -> Any:
        """The stored result of a trial.

        Parameters
        ----------
        key : str
            The trial's :meth:`key`.

        Returns
        -------
        dict or None
            Its summary, or None where it has not run.
        """
        return self.done.get(key)

    def add(self, pairs: Sequence[tuple[str, Any]]) -> None:
        """Store trials' results: appended and flushed to disk before they are used.

        Parameters
        ----------
        pairs : sequence of (str, dict)
            (key, summary) of each trial just run.
        """
        if not pairs:
            return
        lines = []
        for key, summary in pairs:
            text = json.dumps(summary, default=_plain)
            self.done[key] = json.loads(text)  # the same round trip as a resumed one
            lines.append(json.dumps({"key": key, "summary": json.loads(text)}) + "\n")
        try:
            with open(self.path, "a", encoding="utf-8") as f:
                f.write("".join(lines))
                f.flush()
                os.fsync(f.fileno())
        except OSError as exc:
            raise InputError(f"{self.path}: cannot write the tune's checkpoint ({exc})") from None


def _plain(v: Any) -> Any:
    import numpy as np

    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, np.ndarray):
        return v.tolist()
    return repr(v)


@contextlib.contextmanager
def checkpointing(path: Path, resume: bool) -> Iterator[Checkpoint]:
    """Every tune evaluation inside the block is kept in (and read back from) ``path``.

    Parameters
    ----------
    path : Path
        The checkpoint file.
    resume : bool
        Read back what an interrupted tune left there.

    Yields
    ------
    Checkpoint
        The checkpoint (its ``best`` is the best gain set so far).
    """
    cp = Checkpoint(path, resume)
    _ACTIVE.append(cp)
    try:
        yield cp
    finally:
        _ACTIVE.remove(cp)


def active() -> Checkpoint | None:
    """The checkpoint of the tune running now.

    Returns
    -------
    Checkpoint or None
        The innermost :func:`checkpointing` block's, or None outside one.
    """
    return _ACTIVE[-1] if _ACTIVE else None
