"""A sweep's folder: ``sweep.json`` and ``spec.toml``, the Parquet part files of finished
chunks, resume by trial id, and ``results.parquet`` merged from the parts (docs/sweep.md).

Each part file is written to a temporary file and renamed, so it is complete or absent; a
re-run reads the trial ids (:func:`trial_id`) in the parts and runs only the other trials.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from biobalance import __version__
from biobalance.config.errors import InputError
from biobalance.experiments.sweep.columns import METRIC_COLUMNS, ROBOT_COLUMNS, arrow, robot_type
from biobalance.io.atomic import atomic_write

if TYPE_CHECKING:
    from biobalance.experiments.sweep.spec import Sweep

__all__ = [
    "chunk_table",
    "finished_ids",
    "is_complete",
    "merge_parts",
    "part_name",
    "prepare_folder",
    "read_table",
    "trial_id",
    "write_parquet",
]

_HASH_KEY = "biobalance.spec_hash"  # the Parquet metadata key of the spec's hash


def trial_id(trial: Mapping[str, Any]) -> str:
    """A stable hash of a trial's axis values: the same values give the same id in any run.

    Parameters
    ----------
    trial : mapping of str to value
        One value per axis key (JSON-serialisable).

    Returns
    -------
    str
        16 hex digits of the sha256 of the trial as key-sorted JSON.
    """
    text = json.dumps(trial, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _metric_type(pa: Any, key: str, values: list[Any]) -> tuple[Any, list[Any]]:
    """(Arrow type, values) of a metric column; an unknown key's type from its values, JSON
    text where they mix."""
    if key == "outcome":
        return pa.string(), values
    if key in METRIC_COLUMNS:
        return pa.float64(), values
    if key in ROBOT_COLUMNS:
        return robot_type(pa, key), values
    seen = [v for v in values if v is not None]
    if all(isinstance(v, int | float) and not isinstance(v, bool) for v in seen):
        return pa.float64(), values
    if all(isinstance(v, bool) for v in seen):
        return pa.bool_(), values
    if all(isinstance(v, str) for v in seen):
        return pa.string(), values
    return pa.string(), [None if v is None else json.dumps(v) for v in values]


def chunk_table(
    sweep: Sweep, indices: Sequence[int], summaries: Sequence[Mapping[str, Any]]
) -> Any:
    """A chunk's rows as an Arrow table.

    Parameters
    ----------
    sweep : Sweep
        The spec.
    indices : sequence of int
        The chunk's trial indices.
    summaries : sequence of mapping
        The runner's summary of each trial (:func:`biobalance.analysis.outcome.summarize`).

    Returns
    -------
    pyarrow.Table
        ``trial_index``, ``trial_id``, the axes, :data:`METRIC_COLUMNS` and any further
        summary keys (sorted); the spec's hash in the schema's metadata.
    """
    pa, _ = arrow()
    if len(summaries) != len(indices):
        raise RuntimeError(f"the batch engine returned {len(summaries)} rows for {len(indices)}")
    trials = [sweep.trials[i] for i in indices]
    cols: dict[str, Any] = {
        "trial_index": pa.array(indices, pa.int64()),
        "trial_id": pa.array([trial_id(t) for t in trials], pa.string()),
    }
    for key, typ in sweep.column_types.items():
        cols[key] = pa.array([t[key] for t in trials], typ)
    extras = sorted({k for s in summaries for k in s} - set(METRIC_COLUMNS))
    for key in (*METRIC_COLUMNS, *extras):
        typ, values = _metric_type(pa, key, [s.get(key) for s in summaries])
        cols[key] = pa.array(values, typ)
    table = pa.table(cols)
    return table.replace_schema_metadata({_HASH_KEY: sweep.spec_hash})


def write_parquet(path: Path, table: Any) -> None:
    """Write a table to a temporary file beside ``path`` and rename it into place.

    Parameters
    ----------
    path : Path
        The Parquet file.
    table : pyarrow.Table
        Its content.

    Raises
    ------
    InputError
        The file cannot be written (a full disk, no permission), naming it; the temporary
        file is removed, so the folder holds the part whole or not at all.
    """
    _, pq = arrow()
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        pq.write_table(table, tmp)
        os.replace(tmp, path)
    except OSError as exc:  # pyarrow's IO errors are OSErrors too
        tmp.unlink(missing_ok=True)
        raise InputError(f"{path}: cannot write ({_reason(exc)})") from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _reason(exc: OSError) -> str:
    """An OSError's reason in a few words ("No space left on device")."""
    if exc.strerror:
        return exc.strerror
    text = str(exc).strip()
    return text.splitlines()[-1] if text else type(exc).__name__


def read_table(path: Path, columns: Sequence[str]) -> Any:
    """Some columns of a Parquet file.

    Parameters
    ----------
    path : Path
        The file (``results.parquet``).
    columns : sequence of str
        The columns to read.

    Returns
    -------
    pyarrow.Table
        Those columns.
    """
    _, pq = arrow()
    return pq.read_table(path, columns=list(columns))


def part_name(indices: Sequence[int]) -> str:
    """The part file's name of a chunk: ``part-<first>-<last>.parquet``, nine digits each.

    Parameters
    ----------
    indices : sequence of int
        The chunk's trial indices, consecutive.

    Returns
    -------
    str
        The file name.
    """
    return f"part-{indices[0]:09d}-{indices[-1]:09d}.parquet"


def finished_ids(out: Path) -> dict[str, int]:
    """The trials in a folder's part files.

    Parameters
    ----------
    out : Path
        The sweep folder.

    Returns
    -------
    dict of str to int
        Trial id -> trial index of every finished trial.

    Raises
    ------
    InputError
        Naming a part file pyarrow cannot read (damaged, cut short, not Parquet) or one
        without the trial id and index columns.
    """
    from biobalance.io.trajectory_parquet import parquet_refusals

    _, pq = arrow()
    done: dict[str, int] = {}
    for part in sorted((out / "parts").glob("part-*.parquet")):
        with parquet_refusals(part):
            t = pq.read_table(part, columns=["trial_id", "trial_index"])
        done.update(zip(t["trial_id"].to_pylist(), t["trial_index"].to_pylist(), strict=True))
    return done


def merge_parts(out: Path, spec_hash: str) -> Path:
    """Stream the part files, in trial order, into ``results.parquet``.

    One part is in memory at a time; parts hold runs of consecutive trial indices
    (:func:`biobalance.experiments.sweep.executors.chunks`), so their names sort in trial
    order. Runs with other chunk sizes (``--chunk``, or two sweeps on one folder) can leave
    parts that overlap: each trial id is written once, from the first part that holds it. A
    column missing from a part is filled with nulls.

    Parameters
    ----------
    out : Path
        The sweep folder.
    spec_hash : str
        Stored in the file's metadata (:func:`is_complete`).

    Returns
    -------
    Path
        ``out / "results.parquet"``.
    """
    pa, pq = arrow()
    parts = sorted((out / "parts").glob("part-*.parquet"))
    schemas = [pq.read_schema(p) for p in parts]
    schema = pa.unify_schemas(
        [s.remove_metadata() for s in schemas], promote_options="permissive"
    ).with_metadata({_HASH_KEY: spec_hash})
    target = out / "results.parquet"
    tmp = out / f".results.parquet.{os.getpid()}.tmp"
    seen: set[str] = set()  # one row per trial id, whatever chunks the parts were run in
    try:
        with pq.ParquetWriter(tmp, schema) as writer:
            for part in parts:
                t = pq.read_table(part)
                ids = t["trial_id"].to_pylist()
                new = [i not in seen for i in ids]
                if not all(new):  # a trial another part (another --chunk) already holds
                    t = t.filter(pa.array(new, type=pa.bool_()))
                seen.update(ids)
                if len(t) == 0:
                    continue
                for name in schema.names:
                    if name not in t.column_names:
                        t = t.append_column(name, pa.nulls(len(t), schema.field(name).type))
                writer.write_table(t.select(schema.names).cast(schema))
        os.replace(tmp, target)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise InputError(f"{target}: cannot write ({_reason(exc)})") from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return target


def is_complete(path: Path, spec_hash: str, n: int) -> bool:
    """Whether ``results.parquet`` holds this spec's ``n`` trials (then it is not rewritten).

    Parameters
    ----------
    path : Path
        The results file.
    spec_hash : str
        The spec's hash, compared with the one in the file's metadata.
    n : int
        The number of trials.

    Returns
    -------
    bool
        False for a missing, damaged or other spec's file.
    """
    _, pq = arrow()
    if not path.exists():
        return False
    try:
        meta = pq.read_metadata(path)
    except Exception:  # a damaged file is rewritten
        return False
    stored = (meta.metadata or {}).get(_HASH_KEY.encode(), b"").decode()
    return stored == spec_hash and meta.num_rows == n


_LOCKS: list = []  # the sweep folders this process writes: their locks


def prepare_folder(out: Path, sweep: Sweep) -> None:
    """Make ``out`` a folder of this sweep, or refuse one of another.

    A new folder gets ``parts/``, ``spec.toml`` (the spec's text) and ``sweep.json`` (the
    hash, the spec, the number of trials and columns, the biobalance version); temporary
    files an interrupted run left behind are removed.

    Parameters
    ----------
    out : Path
        The sweep folder (``--out``).
    sweep : Sweep
        The spec.

    Raises
    ------
    InputError
        Where ``out`` holds a sweep of another spec hash, an unreadable ``sweep.json``, or
        other files.
    """
    from biobalance.io.out_path import lock_out_dir

    # One sweep per folder at a time (a second one is refused in one line); held to the end.
    _LOCKS.append(lock_out_dir(out))
    meta = out / "sweep.json"
    if meta.exists():
        try:
            stored = json.loads(meta.read_bytes().decode("utf-8"))
        except (OSError, ValueError) as exc:  # UnicodeDecodeError, JSONDecodeError
            raise InputError(f"{meta}: unreadable ({exc}); use another --out") from None
        except RecursionError:  # a file of nested brackets, thousands deep
            raise InputError(f"{meta}: unreadable (nested too deeply); use another --out") from None
        if not isinstance(stored, dict) or not isinstance(stored.get("spec_hash"), str):
            raise InputError(f"{meta}: not a sweep's record (no spec_hash); use another --out")
        if stored.get("spec_hash") != sweep.spec_hash:
            raise InputError(
                f"{out}: holds a sweep of a different spec, parameters or robot "
                f"(stored hash {str(stored.get('spec_hash'))[:12]}, this one "
                f"{sweep.spec_hash[:12]}); use another --out, or delete the folder to start over"
            )
    elif out.exists() and any(out.iterdir()):
        raise InputError(f"{out}: exists and is not a sweep folder (no sweep.json); use another")
    try:
        (out / "parts").mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"{out / 'parts'}: cannot make the folder ({_reason(exc)})") from None
    for stale in [*(out / "parts").glob(".*.tmp"), *out.glob(".*.tmp")]:
        stale.unlink(missing_ok=True)
    if not meta.exists():
        record = {
            "spec_hash": sweep.spec_hash,
            "spec_file": str(sweep.path),
            "n_trials": len(sweep.trials),
            "columns": sweep.trials.columns,
            "biobalance_version": __version__,
            "spec": sweep.spec.model_dump(mode="json"),
        }
        if sweep.twin is not None:  # absent without a twin: the record names only what was used
            record["twin"] = sweep.twin.record()
        atomic_write(out / "spec.toml", sweep.text)
        atomic_write(meta, json.dumps(record, indent=2) + "\n")
