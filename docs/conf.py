"""Sphinx configuration of the documentation site: ``make docs`` builds it into ``site/``.

The pages are MyST Markdown (myst-parser), the tutorial notebook is executed on every build
(myst-nb), the API reference comes from the package's numpydoc docstrings (autodoc,
autosummary, numpydoc), the command-line reference from the ``biobalance`` command's own parsers
(``_ext/cli_reference.py``), and the file-format tables from the parameter models
(``_ext/formats.py``). ``make docs`` runs ``sphinx-build -W --keep-going``: every warning (a
broken link or anchor, a docstring that does not parse, a page missing from the toctree, a
notebook cell that raises) fails the build, all of them reported in one run.
"""

from __future__ import annotations

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "_ext"))

project = "biobalance"
author = "the biobalance authors"
copyright = "the biobalance authors"

extensions = [
    "myst_nb",  # MyST Markdown pages and executed notebooks (it loads myst_parser itself)
    "sphinx.ext.autodoc",
    "numpydoc",
    "api_reference",  # _ext/api_reference.py: one API page per subpackage, its modules in it
    "cli_reference",  # _ext/cli_reference.py: the command-line reference from the commands
    "formats",  # _ext/formats.py: the file-format tables from the package's schemas
]

root_doc = "index"
# Text stays as typed: "--feet" is an option, not an en dash, and quotes stay straight.
smartquotes = False
exclude_patterns = ["_build", "_ext", "**/.ipynb_checkpoints"]
source_suffix = {".md": "myst-nb", ".ipynb": "myst-nb"}

# --- MyST ---------------------------------------------------------------------------------
# Headings up to ### get anchors, so a link like [text](hardware.md#safety-layers) is checked.
myst_heading_anchors = 3
myst_enable_extensions = ["colon_fence"]

# --- the tutorial notebook (myst-nb) --------------------------------------------------------
# Committed without outputs (tests/docs/test_notebook.py) and executed on every build, so its
# figures show what the code does now. A cell that raises stops the notebook with a warning
# that shows the cell and its traceback: an error of the -W build, reported beside the build's
# other warnings (raising instead would abort a parallel build with a bare traceback).
nb_execution_mode = "force"
nb_execution_raise_on_error = False
nb_execution_show_tb = True
nb_execution_in_temp = True  # the files it writes go to a temporary folder, not docs/
nb_execution_timeout = 600  # [s] per cell: a first run after an edit recompiles numba's cache

# --- API reference (autodoc, numpydoc; the pages: _ext/api_reference.py) -----------------
autodoc_default_options = {"member-order": "bysource"}
# Objects are not entries of the table of contents (each page's contents lists its modules):
# with thousands of them, copying the toctree into every page would dominate the build.
toc_object_entries = False
autodoc_typehints = "none"  # numpydoc's Parameters sections give the types, with units
autodoc_use_type_comments = False  # the package annotates; reading every function's source for
# type comments would only cost time
numpydoc_show_class_members = False  # members are documented by autodoc, once
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False
# Docstrings write units and sources in brackets ("K_pass [N/mm] [paper App. A]"): plain
# text in reStructuredText, so nothing needs escaping there.

# --- HTML ---------------------------------------------------------------------------------
html_theme = "furo"
html_title = "biobalance"
html_static_path: list[str] = []
html_show_sourcelink = False
html_copy_source = False


def setup(app):
    """Drop numpydoc's signature-from-docstring lookup.

    It gives a signature to an object that has none of its own (a C function) from the first
    line of its docstring; every object documented here has its own, and the lookup renders
    each docstring a second time, a tenth of the build.
    """
    import numpydoc.numpydoc

    for listener in list(app.events.listeners["autodoc-process-signature"]):
        if listener.handler is numpydoc.numpydoc.mangle_signature:
            app.disconnect(listener.id)
