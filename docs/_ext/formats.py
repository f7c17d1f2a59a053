"""The file-format reference (docs/formats.md), generated from the package's own schemas.

``{file-format} MODEL`` writes one table per TOML table of a file whose schema is the pydantic
model ``MODEL`` (``biobalance.config.params.Params``, ``biobalance.hardware.config.HardwareConfig``,
``biobalance.experiments.sweep.spec.SweepSpec``): each key with its type and bounds (the
model's own validation), its default (``:defaults:`` names a function returning the file's
default values, else the model's), and its meaning. The meaning is the code's: the model's
numpydoc ``Attributes`` section where it has one, else the comment above the field or beside
it in the model's source. A key the code does not explain shows an empty meaning, which
tests/docs/test_formats.py refuses.

``{deviation-keys}`` writes the deviation file's keys from :mod:`biobalance.sim.unknowns` (the
one vocabulary of the robot's unknowns) and the prior ranges ``identify`` fits within
(:data:`biobalance.experiments.identify.deviation.PRIORS`). ``{twin-keys}`` writes the keys a
sweep spec uses to name its actuator twin, from :mod:`biobalance.experiments.sweep.twin`'s key
list.
"""

from __future__ import annotations

import ast
import fnmatch
import functools
import importlib
import inspect
import re
import types
import typing
from pathlib import Path
from typing import Annotated, Any, Literal, get_args, get_origin

import annotated_types
from docutils import nodes
from pydantic import BaseModel
from pydantic.fields import FieldInfo
from pydantic_core import PydanticUndefined
from sphinx.application import Sphinx
from sphinx.util import logging
from sphinx.util.docutils import SphinxDirective

logger = logging.getLogger(__name__)

__all__ = [
    "DeviationKeys",
    "FileFormat",
    "TwinKeys",
    "field_meanings",
    "inline",
    "model_tables",
    "setup",
    "type_text",
]

_SCALAR = {float: "number", int: "integer", str: "string", bool: "true / false"}
_BOUNDS = (
    (annotated_types.Gt, "gt", "> {}"),
    (annotated_types.Ge, "ge", ">= {}"),
    (annotated_types.Lt, "lt", "< {}"),
    (annotated_types.Le, "le", "<= {}"),
    (annotated_types.MinLen, "min_length", "at least {} items"),
    (annotated_types.MaxLen, "max_length", "at most {} items"),
)


def _resolve(obj: str) -> Any:
    module, _, name = obj.rpartition(".")
    return getattr(importlib.import_module(module), name)


def _bounds(metadata: list[Any]) -> list[str]:
    out = []
    for item in metadata:
        for kind, attr, text in _BOUNDS:
            if isinstance(item, kind):
                out.append(text.format(getattr(item, attr)))
        if isinstance(item, FieldInfo):
            out += _bounds(item.metadata)
    return out


def _model_of(annotation: Any) -> tuple[type[BaseModel] | None, bool]:
    """The model an annotation holds (a table, or a list of tables), and whether a list."""
    origin = get_origin(annotation)
    if origin is Annotated:
        return _model_of(get_args(annotation)[0])
    if inspect.isclass(annotation) and issubclass(annotation, BaseModel):
        return annotation, False
    if origin in (tuple, list):
        args = [a for a in get_args(annotation) if a is not Ellipsis]
        if len(args) == 1:
            model, _ = _model_of(args[0])
            return model, model is not None
    if origin in (typing.Union, types.UnionType):
        models = [m for a in get_args(annotation) if (m := _model_of(a))[0] is not None]
        if len(models) == 1:
            return models[0]
    return None, False


def _length(metadata: list[Any]) -> tuple[int | None, int | None]:
    lo = hi = None
    for item in metadata:
        if isinstance(item, FieldInfo):
            lo2, hi2 = _length(item.metadata)
            lo, hi = lo2 if lo2 is not None else lo, hi2 if hi2 is not None else hi
        elif isinstance(item, annotated_types.MinLen):
            lo = item.min_length
        elif isinstance(item, annotated_types.MaxLen):
            hi = item.max_length
    return lo, hi


def type_text(annotation: Any, metadata: list[Any] | None = None) -> str:
    """A field's type in the file's words: ``number (> 0)``, ``3 × number``, ``"a" or "b"``.

    ``n × T`` is a list of exactly n values of type T.
    """
    metadata = metadata or []
    origin = get_origin(annotation)
    lo, hi = _length(metadata)
    if origin in (list, tuple) and lo is not None and lo == hi:
        args = [a for a in get_args(annotation) if a is not Ellipsis]
        bounds = [b for b in _bounds(metadata) if "items" not in b]
        text = f"{lo} × {type_text(args[0])}"
        return f"{text} ({', '.join(bounds)})" if bounds else text
    bounds = _bounds(metadata)
    if annotation is str and lo == 1 and hi is None:
        return "non-empty string"
    if origin is Annotated:
        base, *extra = get_args(annotation)
        text = type_text(base, [*extra])
    elif origin is Literal:
        text = " or ".join(f'"{a}"' if isinstance(a, str) else str(a) for a in get_args(annotation))
    elif origin in (typing.Union, types.UnionType):
        parts = [type_text(a) for a in get_args(annotation) if a is not type(None)]
        text = " or ".join(dict.fromkeys(parts))
        if type(None) in get_args(annotation):
            text += " (optional)"
    elif origin in (list, tuple):
        args = [a for a in get_args(annotation) if a is not Ellipsis]
        if origin is tuple and len(args) > 1:
            text = f"list of {len(args)} {type_text(args[0])}"
        else:
            text = f"list of {type_text(args[0])}" if args else "list"
    elif origin is dict:
        _key, value = get_args(annotation) or (str, Any)
        text = "table" if value is Any else f"table of {type_text(value)}"
    elif inspect.isclass(annotation) and issubclass(annotation, BaseModel):
        text = "table"
    elif annotation is Any:
        text = "value"
    else:
        text = _SCALAR.get(annotation, getattr(annotation, "__name__", str(annotation)))
    return f"{text} ({', '.join(bounds)})" if bounds else text


@functools.cache
def _class_sources(module: str) -> dict[str, str]:
    """Each top-level class's source in ``module``, its file parsed once."""
    path = inspect.getsourcefile(importlib.import_module(module))
    text = Path(path).read_text() if path else ""
    lines = text.splitlines(keepends=True)
    return {
        node.name: "".join(lines[node.lineno - 1 : node.end_lineno])
        for node in ast.parse(text).body
        if isinstance(node, ast.ClassDef)
    }


def _comment_meanings(model: type[BaseModel]) -> dict[str, str]:
    """Each field's comment in the model's source: the lines above it, or the one beside it."""
    meanings: dict[str, str] = {}
    source = _class_sources(model.__module__).get(model.__name__, "")
    above: list[str] = []
    for line in source.splitlines():
        stripped = line.strip()
        if stripped.startswith("#"):
            above.append(stripped.lstrip("#").strip())
            continue
        m = re.match(r"^\s+(\w+)\s*:\s*[^=#]", line)
        if m and m[1] in model.model_fields:
            beside = line.split("  # ", 1)[1].strip() if "  # " in line else ""
            text = " ".join(above) or beside
            # a linter's note is not a meaning
            if text and not re.match(r"^(noqa|type: ignore)", text):
                meanings[m[1]] = text
        above = []
    return meanings


def field_meanings(model: type[BaseModel]) -> dict[str, str]:
    """Each field's meaning: the numpydoc ``Attributes`` section, else the source comments."""
    from numpydoc.docscrape import NumpyDocString

    meanings = _comment_meanings(model)
    doc = NumpyDocString(inspect.getdoc(model) or "")
    for attr in doc["Attributes"]:
        meanings[attr.name] = " ".join(" ".join(attr.desc).split())
    return meanings


def _default_text(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, BaseModel):
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_default_text(v) for v in value) + "]"
    return repr(value)


def model_tables(
    model: type[BaseModel], defaults: BaseModel | None, path: str = "", many: bool = False
) -> list[tuple[str, list[tuple[str, str, str, str]]]]:
    """``(table header, rows)`` for ``model`` and each table below it, depth first.

    A row is ``(key, type, default, meaning)``; the default is ``defaults``' value where
    given (the shipped file's), else the model's default, else "required".
    """
    meanings = field_meanings(model)
    rows: list[tuple[str, str, str, str]] = []
    below: list[tuple[str, list[tuple[str, str, str, str]]]] = []
    for name, field in model.model_fields.items():
        sub, sub_many = _model_of(field.annotation)
        key = f"{path}.{name}" if path else name
        value = getattr(defaults, name, None) if defaults is not None else None
        if sub is not None:
            sub_defaults = value if isinstance(value, BaseModel) else None
            below += model_tables(sub, sub_defaults, key, sub_many)
            if not meanings.get(name):
                continue
        if defaults is not None and not isinstance(value, BaseModel):
            default = _default_text(value)
        elif field.default is not PydanticUndefined:
            default = _default_text(field.default) or "none"
        elif field.default_factory is not None:
            default = _default_text(field.default_factory())
        else:
            default = "required"
        rows.append(
            (name, type_text(field.annotation, field.metadata), default, meanings.get(name, ""))
        )
    header = f"[[{path}]]" if many else (f"[{path}]" if path else "top level")
    return ([(header, rows)] if rows else []) + below


_INLINE = re.compile(r"(?::[\w:]+:)?(``?)(?P<code>[^`]+?)\1(?!`)")


def inline(text: str) -> list[nodes.Node]:
    """A meaning's text with its ``code`` and :role:`name` shown as code, the rest as text."""
    out: list[nodes.Node] = []
    pos = 0
    for m in _INLINE.finditer(text):
        out.append(nodes.Text(text[pos : m.start()]))
        code = m["code"]
        if m[0].startswith(":"):  # a role: the name as written, without a leading ~
            code = code.lstrip("~").rsplit(".", 1)[-1] if code.startswith("~") else code
        out.append(nodes.literal(text=code))
        pos = m.end()
    out.append(nodes.Text(text[pos:]))
    return out


# Column widths [%] of the tables, by their number of columns: the meaning gets the room.
_WIDTHS = {3: (30, 18, 52), 5: (26, 10, 10, 20, 34), 2: (25, 75)}


def _table(head: tuple[str, ...], rows: list[tuple[str, ...]], literal_first: bool = True):
    table = nodes.table(classes=["colwidths-given"])
    group = nodes.tgroup(cols=len(head))
    table += group
    for width in _WIDTHS[len(head)]:
        group += nodes.colspec(colwidth=width)
    thead = nodes.thead()
    group += thead
    thead += nodes.row("", *(nodes.entry("", nodes.paragraph(text=h)) for h in head))
    body = nodes.tbody()
    group += body
    for row in rows:
        tr = nodes.row()
        for k, cell in enumerate(row):
            first, _, below = cell.partition("\n")
            para = nodes.paragraph()
            if k == 0 and literal_first:
                para += nodes.literal(text=first)
            else:
                para.extend(inline(first))
            entry = nodes.entry("", para)
            if below:
                entry += nodes.paragraph("", "", *inline(below))
            tr += entry
        body += tr
    return table


def _table_path(header: str) -> str:
    return header.strip("[]") if header != "top level" else ""


class FileFormat(SphinxDirective):
    """``{file-format} MODEL`` (``:defaults: FUNCTION``): a table per TOML table.

    The directive's content gives the meaning of a key the code does not explain, one per
    line, ``dotted.key: meaning`` (``joints.*.wire_angle_deg``: any table matching). A key
    left without a meaning, or a line naming no key of the model, is a warning, so an error
    of the strict build: the page cannot fall behind the schema.
    """

    required_arguments = 1
    has_content = True
    option_spec: typing.ClassVar[dict[str, Any]] = {"defaults": str}

    def run(self) -> list[nodes.Node]:
        model = _resolve(self.arguments[0])
        defaults = _resolve(self.options["defaults"])() if "defaults" in self.options else None
        given: dict[str, str] = {}
        for line in self.content:
            if line.strip():
                key, _, text = line.partition(":")
                given[key.strip()] = " ".join(text.split())
        used: set[str] = set()
        out: list[nodes.Node] = []
        for header, rows in model_tables(model, defaults):
            path = _table_path(header)
            filled = []
            for key, kind, default, meaning in rows:
                dotted = f"{path}.{key}" if path else key
                match = [g for g in given if fnmatch.fnmatchcase(dotted, g)]
                used.update(match)
                if match:
                    meaning = f"{meaning} {given[match[0]]}".strip() if meaning else given[match[0]]
                if not meaning:
                    self.warn(f"{self.arguments[0]}: no meaning for {dotted!r}")
                filled.append((key, kind, default, meaning))
            out.append(nodes.paragraph("", "", nodes.strong("", "", nodes.literal(text=header))))
            # the key with its type below it: the meaning keeps the width
            keyed = [(f"{key}\n{kind}", default, meaning) for key, kind, default, meaning in filled]
            out.append(_table(("key, type", "default", "meaning"), keyed))
        for key in sorted(set(given) - used):
            self.warn(f"{self.arguments[0]}: {key!r} is no key of the file")
        return out

    def warn(self, text: str) -> None:
        logger.warning(text, location=self.get_location())


class DeviationKeys(SphinxDirective):
    """``{deviation-keys}``: the deviation file's keys, their values and identify's priors."""

    def run(self) -> list[nodes.Node]:
        from biobalance.config.params import JOINTS
        from biobalance.experiments.identify.deviation import PRIORS
        from biobalance.sim import unknowns as u

        keys = [f"{s}.{b}" for s in u.BODY_SCALES for b in u.MODEL_BODIES]
        keys += [u.HARDWARE_SCALES[0], *u.SPRING_KEYS, *u.HARDWARE_SCALES[1:]]
        keys += [f"{o}.{j}" for o in u.JOINT_OFFSETS for j in JOINTS]
        keys += [f"{u.SLACK_KEY}.<servo>"]
        rows = []
        lo, hi = u.SCALE_RANGE
        for key in keys:
            probe = key.replace("<servo>", "servo")
            kind = u.kind_of(probe) or ""
            offset = "offset" in kind or key.startswith((u.SLACK_KEY, *u.JOINT_OFFSETS))
            allowed = f"+-{u.OFFSET_LIMIT_DEG:g} deg" if offset else f"{lo:g} to {hi:g}"
            prior = PRIORS.get(key)
            fit = (
                f"{prior.nominal:g} +- {prior.half_range:g} {prior.unit}".strip()
                if prior
                else "not fitted"
            )
            rows.append((key, "deg" if offset else "scale", f"{u.nominal(probe):g}", allowed, fit))
        return [_table(("key", "unit", "nominal", "accepted", "identify's prior"), rows)]


class TwinKeys(SphinxDirective):
    """``{twin-keys}``: the spec keys that name the actuator twin, from its module's list."""

    def run(self) -> list[nodes.Node]:
        from biobalance.experiments.sweep import twin

        rows: list[tuple[str, str]] = []
        for line in (twin.__doc__ or "").splitlines():
            m = re.match(r"^``(\w+)``\s{2,}(.*)$", line)
            if m:
                rows.append((m[1], m[2].strip()))
            elif rows and line.startswith(" " * 8) and line.strip():
                rows[-1] = (rows[-1][0], f"{rows[-1][1]} {line.strip()}")
            elif rows and not line.strip():
                break
        return [_table(("key", "meaning"), rows)]


def setup(app: Sphinx) -> dict[str, Any]:
    app.add_directive("file-format", FileFormat)
    app.add_directive("deviation-keys", DeviationKeys)
    app.add_directive("twin-keys", TwinKeys)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
