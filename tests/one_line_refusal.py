"""Run the ``biobalance`` command in process and require a one-line refusal: exit 2, one
``error: ...`` line on standard error holding every needle given."""

from __future__ import annotations

import sys

import pytest

from biobalance.cli.main import main


def refused(argv: list[str], capsys, monkeypatch, *needles: str) -> str:
    """The refusal's line, after checking it (pytest's ``capsys`` and ``monkeypatch``)."""
    monkeypatch.setattr(sys, "argv", ["biobalance", *argv])
    with pytest.raises(SystemExit) as exc:
        main()
    err = capsys.readouterr().err.strip()
    assert exc.value.code == 2, err
    assert "\n" not in err and err.startswith("error: "), err
    for needle in needles:
        assert needle in err, (needle, err)
    return err
