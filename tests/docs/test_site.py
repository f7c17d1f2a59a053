"""The documentation site's structure (docs/): every page in a table of contents, under the
kind of page it is, and the generators of the reference pages on the package as it is.

The build itself (`make docs`, Sphinx with warnings as errors) runs in CI after the suite;
these checks are the cheap part of it, in-process, without building.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs"
sys.path.insert(0, str(DOCS / "_ext"))

# The captions of docs/index.md's tables of contents: the four kinds of page, and the
# developers' pages.
CAPTIONS = ("Tutorials", "How-to guides", "Explanation", "Reference", "Developing biobalance")


def toctrees(page: Path) -> dict[str, list[str]]:
    """``{caption: [entry, ...]}`` of a MyST page's toctree blocks (no caption: "")."""
    trees: dict[str, list[str]] = {}
    for block in re.findall(r"^```\{toctree\}\n(.*?)^```", page.read_text(), re.M | re.S):
        lines = block.splitlines()
        caption = next(
            (ln.split(":", 2)[2].strip() for ln in lines if ln.startswith(":caption:")), ""
        )
        entries = [ln.strip() for ln in lines if ln.strip() and not ln.startswith(":")]
        trees.setdefault(caption, []).extend(entries)
    return trees


def listed_pages() -> set[str]:
    """Every page a table of contents names, as a path below docs/ without its suffix."""
    names: set[str] = set()
    for page in DOCS.rglob("*.md"):
        folder = page.parent.relative_to(DOCS)
        for entries in toctrees(page).values():
            names.update((folder / e).as_posix().removeprefix("./") for e in entries)
    return names


def source_pages() -> set[str]:
    pages = {p for p in DOCS.rglob("*") if p.suffix in (".md", ".ipynb")}
    return {p.relative_to(DOCS).with_suffix("").as_posix() for p in pages} - {"index"}


def test_every_page_is_in_a_table_of_contents():
    missing = source_pages() - listed_pages()
    assert not missing, f"pages in no toctree (add them to docs/index.md): {sorted(missing)}"
    stale = listed_pages() - source_pages()
    assert not stale, f"toctree entries without a page: {sorted(stale)}"


def test_the_home_page_sorts_the_pages_by_kind():
    trees = toctrees(DOCS / "index.md")
    assert tuple(trees) == CAPTIONS
    assert "tutorial" in trees["Tutorials"] and "first-run" in trees["Tutorials"]
    assert {"cli", "formats", "api/index"} <= set(trees["Reference"])
    # no page under two kinds
    entries = [e for tree in trees.values() for e in tree]
    assert len(entries) == len(set(entries))


HISTORY = re.compile(
    r"\bissue \d+|\bissue\d+_|\bhelper\b|\bdraw \d+\b|\bwave \d+\b|\bas before\b|"
    r"\bbefore this change\b|\bafter this change\b",
    re.I,
)


def test_no_page_tells_the_project_history():
    """A page describes what is, not how it came to be: no issue numbers, helpers, draws."""
    found = []
    for page in sorted(DOCS.rglob("*.md")):
        for n, line in enumerate(page.read_text().splitlines(), 1):
            if HISTORY.search(line):
                found.append(f"{page.relative_to(ROOT)}:{n}: {line.strip()}")
    figures = [f.name for f in (DOCS / "figures").iterdir() if re.match(r"issue\d", f.name)]
    assert not found and not figures, "\n".join(found + figures)


def test_the_cli_reference_lists_every_command_with_its_options():
    """docs/cli.md's generator walks the commands `biobalance` runs (nothing retyped)."""
    from cli_reference import _root_command

    command, ctx = _root_command()
    names = command.list_commands(ctx)
    assert {"simulate", "run", "identify", "sweep", "tune", "view"} <= set(names)
    simulate = command.get_command(ctx, "simulate")
    sub = simulate.context_class(simulate, info_name="simulate", parent=ctx)
    records = dict(
        p.get_help_record(sub) for p in simulate.get_params(sub) if p.get_help_record(sub)
    )
    assert "--duration NUMBER" in records and "[s]" in records["--duration NUMBER"]


@pytest.mark.parametrize(
    ("model", "table", "key"),
    [
        ("biobalance.config.params.Params", "[controller]", "kp"),
        ("biobalance.hardware.config.HardwareConfig", "[[servos]]", "min_us"),
        ("biobalance.experiments.sweep.spec.SweepSpec", "[map]", "bins"),
    ],
)
def test_the_format_tables_come_from_the_schemas(model, table, key):
    """docs/formats.md's tables: one per TOML table of the model, with its keys and bounds."""
    import importlib

    from formats import model_tables

    module, _, name = model.rpartition(".")
    cls = getattr(importlib.import_module(module), name)
    tables = dict(model_tables(cls, None))
    assert table in tables, sorted(tables)
    rows = {r[0]: r for r in tables[table]}
    assert key in rows
    assert rows[key][1] != ""  # a type


def test_the_parameter_table_has_every_key_with_its_default_and_meaning():
    from formats import model_tables

    from biobalance.config.params import Params, default_text, load_params

    tables = dict(model_tables(Params, load_params()))
    keys = {f"{h.strip('[]')}.{r[0]}" for h, rows in tables.items() for r in rows}
    # every key of the shipped parameter file (the list of pushes is a table of its own)
    shipped = set(re.findall(r"^(\w+) *=", default_text(), re.M))
    assert shipped <= {k.rsplit(".", 1)[1] for k in keys}
    missing = [k for h, rows in tables.items() for r in rows if not r[3] for k in [r[0]]]
    assert not missing, missing
    assert dict((r[0], r) for r in tables["[controller]"])["kd_over_kp"][2] == str(
        load_params().controller.kd_over_kp
    )
