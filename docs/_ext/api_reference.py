"""The API reference pages: ``{api-package} NAME`` documents a package and each of its modules.

One page per subpackage (``docs/api/*.md``), each module of it a section of that page, found
by walking the package (a module added later appears without editing any page). Each object
of a module's ``__all__`` is documented once, in the module that defines it
(:func:`own_members`): a package's ``__all__`` re-exports its modules' names, the API a user
imports.

The docstrings are numpydoc (``numpydoc`` renders their sections) and write an absolute value
as ``|x|`` and a norm as ``|F_t|``: plain text in the package, but a substitution reference in
reStructuredText. :func:`literal_bars` escapes those bars before autodoc parses a docstring.
"""

from __future__ import annotations

import importlib
import pkgutil
import re
from typing import Any

from docutils import nodes
from docutils.statemachine import StringList
from sphinx.application import Sphinx
from sphinx.util.docutils import SphinxDirective
from sphinx.util.nodes import nested_parse_with_titles

__all__ = ["ApiPackage", "literal_bars", "own_members", "public_modules", "setup"]

_LITERAL = re.compile(r"(``.*?``)")
# ``key``   meaning / - ``key``, ``other``   meaning: a key column, two spaces or more, text
_ALIGNED = re.compile(
    r"^(?P<indent>\s*)(?P<bullet>- )?(?P<key>``[^`]+``(?:, ``[^`]+``)*)\s{2,}(?P<text>\S.*)$"
)
_TABLE_RULE = re.compile(r"^\s*=+(\s+=+)+\s*$")
_ALIGNED_DONE = re.compile(r"^\s*(- ``|``|\s{4})")


def public_modules(package: str) -> list[str]:
    """``package`` and every module below it whose dotted name has no ``_``-prefixed part."""
    names = [package]
    module = importlib.import_module(package)
    for info in pkgutil.walk_packages(getattr(module, "__path__", []), prefix=package + "."):
        if not any(part.startswith("_") for part in info.name.split(".")):
            names.append(info.name)
    return names


def own_members(name: str) -> list[str]:
    """The names of ``name.__all__`` that ``name`` defines itself.

    An object defined elsewhere (a package re-exporting its modules' names, a module
    re-exporting another's) is documented where it is defined; a package's constants are
    its modules' too.
    """
    module = importlib.import_module(name)
    is_package = hasattr(module, "__path__")
    own = []
    for member in getattr(module, "__all__", ()):
        where = getattr(getattr(module, member), "__module__", None)
        if where == name or (where is None and not is_package):
            own.append(member)
    return own


def _indent(line: str) -> int:
    return len(line) - len(line.lstrip())


def _aligned_items(lines: list[str]) -> list[str]:
    """Aligned two-column lists as definition lists (bulleted ones as bullets).

    The docstrings list keys in a column with their meaning beside it, continued under the
    meaning (``feet``    "fixed" or "contact" ...). reStructuredText reads the continuation
    as an unexpected indentation; each item becomes ``key`` with its meaning indented below.
    """
    out: list[str] = []
    rules = [k for k, line in enumerate(lines) if _TABLE_RULE.match(line)]
    i = 0
    while i < len(lines):
        inside_table = bool(rules) and rules[0] <= i <= rules[-1]  # a simple table's rows
        m = None if inside_table else _ALIGNED.match(lines[i])
        if m is None:
            out.append(lines[i])
            i += 1
            continue
        column, indent = m.start("text"), m["indent"]
        text = [m["text"]]
        i += 1
        while i < len(lines) and lines[i].strip() and _indent(lines[i]) >= column:
            text.append(lines[i].strip())
            i += 1
        if out and out[-1].strip() and not _ALIGNED_DONE.match(out[-1]):
            out.append("")
        if m["bullet"]:
            out.append(f"{indent}- {m['key']}: {' '.join(text)}")
        else:
            out += [f"{indent}{m['key']}", f"{indent}    {' '.join(text)}"]
        if i < len(lines) and lines[i].strip() and not _ALIGNED.match(lines[i]):
            out.append("")
    return out


def _literal_diagrams(lines: list[str]) -> list[str]:
    """An indented block after a paragraph that ends in ``:`` as a literal block (``::``).

    The docstrings draw data flows and equations as indented text after a colon; read as a
    block quote, their own indentation would be an error.
    """
    out = list(lines)
    for i in range(len(out) - 2):
        head, blank, body = out[i], out[i + 1], out[i + 2]
        if (
            head.rstrip().endswith(":")
            and not head.rstrip().endswith("::")
            and not blank.strip()
            and body.strip()
            and _indent(body) > _indent(head)
            and not _ALIGNED.match(body)
        ):
            out[i] = head.rstrip() + ":"
    return out


def literal_bars(app: Sphinx, what: str, name: str, obj: Any, options: Any, lines: list[str]):
    """Make the package's plain-text docstring habits valid reStructuredText, in place.

    Run on autodoc-process-docstring before numpydoc: ``|x|`` (an absolute value, not a
    substitution) is escaped outside inline literals, aligned key lists become definition
    lists (:func:`_aligned_items`), and indented diagrams literal blocks
    (:func:`_literal_diagrams`).
    """
    for i, line in enumerate(lines):
        parts = _LITERAL.split(line)
        lines[i] = "".join(p if k % 2 else p.replace("|", r"\|") for k, p in enumerate(parts))
    lines[:] = _literal_diagrams(_aligned_items(lines))


class ApiPackage(SphinxDirective):
    """``{api-package} biobalance.sim``: the package, then one section per module."""

    required_arguments = 1

    def run(self) -> list[nodes.Node]:
        package = self.arguments[0]
        text: list[str] = []
        for k, name in enumerate(public_modules(package)):
            # MyST Markdown: the directive's content is parsed as the page around it is, and
            # autodoc's output is reStructuredText, hence eval-rst.
            text += [("# " if k == 0 else "## ") + name, "", "```{eval-rst}"]
            text += [f".. automodule:: {name}"]
            members = own_members(name)
            if members:
                text += [f"   :members: {', '.join(members)}"]
            text += ["```", ""]
        node = nodes.section()
        node.document = self.state.document
        nested_parse_with_titles(
            self.state, StringList(text, source=self.get_source_info()[0]), node
        )
        return node.children


def setup(app: Sphinx) -> dict[str, Any]:
    app.add_directive("api-package", ApiPackage)
    app.connect("autodoc-process-docstring", literal_bars, priority=400)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
