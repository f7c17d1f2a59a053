"""The ``{biobalance-cli}`` directive: the command-line reference, generated from the commands.

It walks the click command that ``biobalance`` runs (``biobalance.cli.main``: the typer app as
a click group, with the readable value names ``--help`` prints, ``readable_metavars``) and
writes, for every command, its usage line, its help text and a table of its arguments and
options, each with the help record ``--help`` shows (unit in brackets, default,
``[required]``). Nothing is typed twice, so the page cannot drift from the commands.
(sphinx-click would do this for plain click; typer carries its own copy of click, whose
classes sphinx-click does not accept.)
"""

from __future__ import annotations

from typing import Any

from docutils import nodes
from sphinx.application import Sphinx
from sphinx.util.docutils import SphinxDirective

__all__ = ["CliReference", "setup"]


def _root_command() -> tuple[Any, Any]:
    """The ``biobalance`` click group and its root context, as ``biobalance`` builds them."""
    import typer

    from biobalance.cli.main import PROG, app
    from biobalance.cli.options import readable_metavars

    command = readable_metavars(typer.main.get_command(app))
    return command, command.context_class(command, info_name=PROG)


def _paragraphs(text: str) -> list[nodes.Node]:
    """A help text as paragraphs (blank lines between), each line of a ``\\b`` block kept."""
    out: list[nodes.Node] = []
    for block in text.strip().split("\n\n"):
        if block.startswith("\b"):
            out.append(nodes.literal_block(text=block.lstrip("\b\n")))
        else:
            out.append(nodes.paragraph(text=" ".join(block.split())))
    return out


def _options_table(records: list[tuple[str, str]]) -> nodes.table:
    table = nodes.table(classes=["cli-options"])
    group = nodes.tgroup(cols=2)
    table += group
    group += nodes.colspec(colwidth=30)
    group += nodes.colspec(colwidth=70)
    head = nodes.thead()
    group += head
    head += nodes.row(
        "", *(nodes.entry("", nodes.paragraph(text=t)) for t in ("option", "what it sets"))
    )
    body = nodes.tbody()
    group += body
    for opts, help_text in records:
        row = nodes.row()
        row += nodes.entry("", nodes.paragraph("", "", nodes.literal(text=opts)))
        row += nodes.entry("", nodes.paragraph(text=" ".join(help_text.split())))
        body += row
    return table


def _command_section(command: Any, ctx: Any, directive: SphinxDirective) -> nodes.section:
    path = ctx.command_path
    anchor = nodes.make_id(path)  # "biobalance-run": a page links to cli.md#biobalance-run
    section = nodes.section(ids=[anchor], names=[nodes.fully_normalize_name(path)])
    directive.env.get_domain("std").note_hyperlink_target(
        anchor, directive.env.docname, anchor, path
    )
    section += nodes.title(text=path)
    section += nodes.literal_block(text=command.get_usage(ctx).strip())
    if command.help:
        section.extend(_paragraphs(command.help))
    records = [r for p in command.get_params(ctx) if (r := p.get_help_record(ctx)) is not None]
    if records:
        section += _options_table(records)
    if command.epilog:
        section.extend(_paragraphs(command.epilog))
    for name in getattr(command, "list_commands", lambda _ctx: [])(ctx):
        sub = command.get_command(ctx, name)
        if sub is None or sub.hidden:
            continue
        sub_ctx = sub.context_class(sub, info_name=name, parent=ctx)
        section += _command_section(sub, sub_ctx, directive)
    directive.state.document.note_implicit_target(section, section)
    return section


class CliReference(SphinxDirective):
    """``{biobalance-cli}``: one section per command, nested as the commands are."""

    has_content = False

    def run(self) -> list[nodes.Node]:
        command, ctx = _root_command()
        return [_command_section(command, ctx, self)]


def setup(app: Sphinx) -> dict[str, Any]:
    app.add_directive("biobalance-cli", CliReference)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
