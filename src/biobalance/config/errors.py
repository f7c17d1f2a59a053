"""The one exception type for bad input: the CLI prints its message on one line, exits 2."""

__all__ = ["InputError", "dotted_keys", "read_toml"]


class InputError(Exception):
    """A user-supplied file, option or value is wrong; the message names what and where.

    The message is one line (the CLI prints it after ``error:`` and exits with status 2).
    """


def read_toml(path, what: str) -> dict:
    """Read and parse a TOML file.

    Parameters
    ----------
    path : str or pathlib.Path
        The file.
    what : str
        What the file is for, for the error message ("parameter file", "hardware file").

    Returns
    -------
    dict
        The parsed document.

    Raises
    ------
    InputError
        Naming the file, if it cannot be read or is not valid TOML.
    """
    import tomllib
    from pathlib import Path

    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise InputError(f"{path}: cannot read {what} ({exc.strerror or exc})") from None
    try:
        text = raw.decode("utf-8")  # TOML is UTF-8, whatever the locale
    except UnicodeDecodeError as exc:
        raise InputError(
            f"{path}: {what} is not UTF-8 text (byte {raw[exc.start]:#04x} at offset "
            f"{exc.start}): not a TOML file"
        ) from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{path}: not valid TOML ({exc})") from None
    except RecursionError:  # a file of nested brackets, thousands deep
        raise InputError(f"{path}: not valid TOML (nested too deeply)") from None


def dotted_keys(table: dict, leaf=None, prefix: str = "") -> dict:
    """A parsed TOML document's nested tables as dotted keys: ``[base.simulation]
    duration_s = 1`` as ``{"base.simulation.duration_s": 1}``.

    Parameters
    ----------
    table : dict
        Nested tables, as :func:`read_toml` returns them.
    leaf : callable, optional
        ``leaf(table)`` True for a table that is a value, not more keys (a sweep's range
        ``{low, high}``); None: every table is more keys.
    prefix : str, optional
        Put before every key.

    Returns
    -------
    dict
        Dotted key to value, in the document's order.
    """
    flat: dict = {}
    for key, value in table.items():
        if isinstance(value, dict) and not (leaf and leaf(value)):
            flat.update(dotted_keys(value, leaf, f"{prefix}{key}."))
        else:
            flat[f"{prefix}{key}"] = value
    return flat
