"""Golden outputs: what each CLI command a user can type writes, byte for byte.

Each case is one CLI command. ``record.py`` ran every case (first on the package's earlier flat
layout, commit 284afc4; re-recorded only for documented, intended changes) and stored the
sha256 of every file it wrote in ``baseline.json``; ``tests/golden/test_golden.py`` runs the
same commands on today's code and requires the same bytes.
Files whose content legitimately depends on where or when they were written (absolute paths,
wall-clock times, figures whose PNG encoder stamps metadata) are normalised or skipped, as
``digest`` says; JSON numbers are hashed to the trajectories' ten significant digits. The
contact cases' bytes hold on the locked MuJoCo only (:func:`byte_mismatches`); every case's
output is also checked against physics (``physics.py``), in every environment.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
from pathlib import Path

import cli_process

ROOT = Path(__file__).resolve().parents[2]
MAESTRO = str(ROOT / "examples" / "hardware" / "maestro.toml")
SSC = str(ROOT / "examples" / "hardware" / "pololu-ssc.toml")

# name -> CLI arguments after "biobalance"; "{out}" is the case's output folder.
CASES: dict[str, list[str]] = {
    "default": ["simulate", "--out", "{out}", "--duration", "2"],
    "default_ic": ["simulate", "--out", "{out}", "--duration", "2", "--ic-ankle", "-0.02"],
    "python_engine": ["simulate", "--out", "{out}", "--duration", "1", "--engine", "python"],
    "constant": ["simulate", "--out", "{out}", "--duration", "2", "--controller", "constant"],
    "pid": ["simulate", "--out", "{out}", "--duration", "2", "--controller", "pid"],
    "no_passive": ["simulate", "--out", "{out}", "--duration", "1", "--no-passive"],
    "sampled": ["simulate", "--out", "{out}", "--duration", "1", "--muscles", "sampled"],
    "contact": ["simulate", "--out", "{out}", "--duration", "2", "--feet", "contact"],
    "suspend": ["simulate", "--out", "{out}", "--duration", "1", "--feet", "contact", "--suspend"],
    "twin_maestro": [
        "simulate",
        "--out",
        "{out}",
        "--duration",
        "1",
        "--feet",
        "contact",
        "--actuators",
        "servo",
        "--hardware",
        MAESTRO,
    ],
    "twin_ssc_fixed": [
        "simulate",
        "--out",
        "{out}",
        "--duration",
        "1",
        "--actuators",
        "servo",
        "--hardware",
        SSC,
    ],
    "twin_ideal": [
        "simulate",
        "--out",
        "{out}",
        "--duration",
        "1",
        "--actuators",
        "servo",
        "--hardware",
        MAESTRO,
        "--ideal-servos",
        "--servo-imperfection",
        "deadband",
    ],
    "disturbances": [
        "simulate",
        "--out",
        "{out}",
        "--duration",
        "1.5",
        "--feet",
        "contact",
        "--push",
        "trunk,10,0,0.5,0.1",
        "--floor-accel",
        "0.8,0.1,0.5",
        "--sensor-noise-deg",
        "0.1,0.1,0.1",
        "--sensor-bias-deg",
        "0.05,0,0",
        "--delay-ms",
        "3",
    ],
    "disturbances_fixed": [
        "simulate",
        "--out",
        "{out}",
        "--duration",
        "1",
        "--push",
        "trunk,5,0,0.3,0.1",
    ],
    "reproduce": ["reproduce", "--out", "{out}", "--duration", "3"],
    "diagnose": ["diagnose", "--out", "{out}", "--duration", "0.6"],
    "sweep_gains": [
        "sweep",
        "--spec",
        str(ROOT / "examples/sweeps/gains.toml"),
        "--out",
        "{out}",
        "--workers",
        "2",
    ],
}

SKIP_SUFFIXES = (".png", ".gif", ".mp4")

# Reports name the modules they describe; the restructuring renamed modules (and nothing else),
# so report text is compared with each new dotted name read as the old one.
RENAMED_MODULES = {
    "biobalance.experiments.gain_search": "biobalance.gain_search",
    "biobalance.analysis.outcome": "biobalance.analysis",
    "biobalance.sim.loop": "biobalance.closed_loop",
    "biobalance.sim.twin": "biobalance.twin",
    "biobalance.experiments.reproduce": "biobalance.reproduce",
    "biobalance.experiments.diagnose": "biobalance.diagnose",
    "biobalance.control.muscle": "biobalance.muscle",
}


def _old_module_names(text: str) -> str:
    for new, old in RENAMED_MODULES.items():
        text = text.replace(new, old)
    return text


# What a JSON file may hold that depends on where or when it was written, not on what the
# package computed: a path, a wall-clock time.
UNHASHED_KEYS = ("path", "elapsed_s")
# JSON numbers and a Parquet table's floats are hashed to the trajectory CSV's precision
# ("%.10g"): a summary's statistics (a sum, np.polyfit's least squares, MuJoCo's weld forces)
# differ in their last bits between numpy, OpenBLAS and MuJoCo releases while every
# trajectory.csv keeps its bytes.
JSON_DIGITS = 10


def _digits(value):
    return float(f"{value:.{JSON_DIGITS}g}") if isinstance(value, float) else value


def _canonical_json(path: Path) -> bytes:
    data = json.loads(path.read_text())

    def strip(obj):
        if isinstance(obj, dict):
            return {k: strip(v) for k, v in obj.items() if k not in UNHASHED_KEYS}
        if isinstance(obj, list):
            return [strip(v) for v in obj]
        return _digits(obj)

    return json.dumps(strip(data), sort_keys=True).encode()


def _canonical_parquet(path: Path) -> bytes:
    import pyarrow.parquet as pq

    table = pq.read_table(path)
    cols = sorted(c for c in table.column_names if c not in ("elapsed_s",))
    columns = ([_digits(v) for v in table.column(c).to_pylist()] for c in cols)
    rows = sorted(zip(*columns, strict=True), key=repr)
    return repr((cols, rows)).encode()


def digest(folder: Path) -> dict[str, str]:
    """sha256 of every file under ``folder`` (figures skipped: their bytes carry metadata)."""
    out: dict[str, str] = {}
    parquet_parts = sorted(folder.rglob("*.parquet"))
    for path in sorted(folder.rglob("*")):
        if not path.is_file() or path.suffix in SKIP_SUFFIXES or path.suffix == ".parquet":
            continue
        rel = path.relative_to(folder).as_posix()
        data = _canonical_json(path) if path.suffix == ".json" else path.read_bytes()
        text = (
            data.decode(errors="replace").replace(str(folder), "{out}").replace(str(ROOT), "{root}")
        )
        if path.suffix == ".md":
            text = _old_module_names(text)
        out[rel] = hashlib.sha256(text.encode()).hexdigest()
    if parquet_parts:
        h = hashlib.sha256()
        rows = b"".join(_canonical_parquet(p) for p in parquet_parts)
        h.update(rows)
        out["*.parquet"] = h.hexdigest()
    return out


# The last bits of a sum depend on the SIMD code numpy and OpenBLAS pick for the processor
# (numpy's AVX-512 loops add in another order than its AVX2 ones): the cases run on the AVX2
# code everywhere, so that a baseline recorded on one x86-64 machine holds on another.
PINNED_CPU_ENV = {
    "NPY_DISABLE_CPU_FEATURES": "AVX512F AVX512CD AVX512_SKX AVX512_CLX AVX512_CNL AVX512_ICL "
    "AVX512_SPR",
    "OPENBLAS_CORETYPE": "Haswell",
}
LOCK = ROOT / "requirements.lock"


def lock_mismatches(names: tuple[str, ...] | None = None) -> list[str]:
    """The locked packages whose installed version is not the lock's (``name lock != here``).

    Parameters
    ----------
    names : tuple of str, optional
        Only these packages (None: every locked one).
    """
    from importlib.metadata import PackageNotFoundError, version

    from packaging.requirements import Requirement

    out = []
    for line in LOCK.read_text().splitlines():
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        req = Requirement(line.strip())
        if req.marker is not None and not req.marker.evaluate():
            continue
        if names is not None and req.name not in names:
            continue
        (pin,) = req.specifier
        try:
            here = version(req.name)
        except PackageNotFoundError:
            here = "missing"
        if here != pin.version:
            out.append(f"{req.name} {pin.version} != {here}")
    return out


# Cases whose trajectories come from MuJoCo's contact solver (feet on the floor, somewhere in
# the case): its results move between MuJoCo releases (4.0.1 -> 4.2.0 moved every contact
# case's trajectory in the 8th digit), so their bytes are compared on the locked MuJoCo only.
# Every other case's bytes (the fixed-feet runs: the closed-form batch engine, or MuJoCo
# without contacts) are compared in every supported environment.
CONTACT_CASES = frozenset(
    {name for name, args in CASES.items() if "contact" in args}
    | {"reproduce", "diagnose", "twin_ssc_fixed", "twin_ideal"}
)


def byte_mismatches(name: str) -> list[str]:
    """Why case ``name``'s bytes cannot be compared here (empty: they can).

    Parameters
    ----------
    name : str
        A :data:`CASES` name.
    """
    return lock_mismatches(("mujoco",)) if name in CONTACT_CASES else []


def run_case(name: str, out: Path) -> dict[str, str]:
    exe = Path(sys.executable).parent / "biobalance"
    args = [a.replace("{out}", str(out)) for a in CASES[name]]
    r = cli_process.run(
        [str(exe), *args],
        capture_output=True,
        text=True,
        timeout=900,
        cwd=out.parent,
        env={**os.environ, **PINNED_CPU_ENV},
    )
    if r.returncode != 0:
        raise RuntimeError(f"{name}: exit {r.returncode}\n{r.stderr[-2000:]}")
    return digest(out)
