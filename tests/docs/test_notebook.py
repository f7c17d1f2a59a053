"""The tutorial notebook, ``notebooks/from_paper_to_robot.ipynb``, runs from top to bottom.

It is committed without outputs and executed here (nbclient, the venv's kernel) and by the docs
build (myst-nb, docs/conf.py), so a change to the package that breaks it fails the suite, and
the figures in the docs are those of the current code.
"""

from __future__ import annotations

from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOK = Path(__file__).resolve().parents[2] / "notebooks" / "from_paper_to_robot.ipynb"


def code_cells(nb: nbformat.NotebookNode) -> list[nbformat.NotebookNode]:
    return [c for c in nb.cells if c.cell_type == "code"]


def test_notebook_is_committed_without_outputs():
    # Outputs are made by the build; committed ones would go stale and bloat the history.
    nb = nbformat.read(NOTEBOOK, as_version=4)
    nbformat.validate(nb)
    stale = [i for i, c in enumerate(code_cells(nb)) if c.outputs or c.execution_count]
    assert not stale, f"code cells with outputs: {stale} (clear them before committing)"


@pytest.fixture(scope="module")
def executed(tmp_path_factory) -> nbformat.NotebookNode:
    nb = nbformat.read(NOTEBOOK, as_version=4)
    cwd = tmp_path_factory.mktemp("notebook")  # it writes only to its own temporary folder
    # 600 s per cell: the first run after a source edit recompiles numba's cache (minutes).
    client = NotebookClient(
        nb,
        timeout=600,
        kernel_name="python3",
        resources={"metadata": {"path": str(cwd)}},
    )
    client.execute()  # raises CellExecutionError, with the cell and its traceback, on failure
    return nb


def test_every_cell_runs_without_error(executed):
    errors = [
        (i, o.get("ename"))
        for i, c in enumerate(code_cells(executed))
        for o in c.outputs
        if o.output_type == "error"
    ]
    assert not errors


def test_every_figure_is_shown(executed):
    # A cell that draws a figure must leave it in its outputs: that is what the docs show.
    # (biobalance's PNG writers switch matplotlib to a file-only backend, on which plt.show()
    # displays nothing; the notebook's show() function displays the figure object instead.)
    draws = ("show(fig)", "four_ics(", "display(Image(")  # the notebook's ways to show one
    drawing = [
        c
        for c in code_cells(executed)
        if any(line.strip().startswith(draws) for line in c.source.splitlines())
    ]
    assert drawing, "the tutorial draws no figure"
    blank = [
        c.source.splitlines()[0]
        for c in drawing
        if not any("image/png" in o.get("data", {}) for o in c.outputs)
    ]
    assert not blank, f"cells whose figure did not appear: {blank}"
