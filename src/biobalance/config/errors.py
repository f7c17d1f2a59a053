"""The one exception type for bad input: the CLI prints its message on one line, exits 2."""

__all__ = ["InputError", "read_toml"]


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
