"""``'%.10g' % x`` for a whole array at once, the same bytes as Python's, ~40x faster.

Python formats a double with David Gay's correctly rounded ``dtoa``: about 0.3 us a value,
which made writing a 20 s ``trajectory.csv`` (860 000 values) take longer than simulating it.
Here each value is rounded to 10 significant digits in a compiled loop. The product
p = fl(a 10**s) (10**s exact for s <= 22) is within 2**-20 of the exact a 10**s while
p < 1e10, so where p's fraction is farther than :data:`_FAST_TOL` from one half it rounds as
the exact product does; otherwise ``a * 10**s`` is formed exactly as a sum of doubles
(Dekker's two-product), so the digits are the exactly rounded ones. Where even that is not
decisive (a value within 1e-9 of a rounding tie, a magnitude outside [1e-35, 1e9], NaN,
infinity) the value is left to Python's own ``%`` operator, so every byte is Python's
(tests/io/test_io_format.py compares millions of values with Python's ``%``, the independent
reference). Large tables are cut into blocks of rows formatted on every core at once (the
kernel releases the GIL) and handed over in order (:func:`format_rows_chunks`), so a file is
written while the rest is formatted; the bytes do not depend on the blocks.

The presentation is C's ``%g`` with precision 10 [C11 7.21.6.1; Python's printf-style
formatting]: exponent X of the rounded value; ``-4 <= X < 10``: fixed notation, otherwise
``d.ddde+XX``; trailing zeros and a trailing point removed.
"""

from __future__ import annotations

import itertools
import math
import os
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from numba import njit, uint64

__all__ = ["format_rows", "format_rows_chunks"]

_MAX_CHARS = 24  # per value: sign, 10 digits, point, "e-XX" (17) with room to spare
_SPLIT = 134217729.0  # 2**27 + 1: Dekker's splitting constant for 53-bit doubles
_FAST_TOL = 1e-5  # [estimate] ten times the 2**-20 error of one rounded product below 1e10
_TIE_TOL = 1e-9  # [estimate] far above the ~1e-20 error of the sums below, far below 0.5
# 10**k, k <= 22, exactly (5**22 < 2**53); int -> float conversion rounds correctly
_POW10 = np.array([float(10**k) for k in range(23)])
_POW10U = np.array([10**k for k in range(11)], np.uint64)  # exactly
_POW10F = np.array([10.0**k for k in range(-37, 12)])  # 10**k at index k + 37 (within an ulp)
# "00", "01", ..., "99": two digits per division by 100 (half the dependent divisions)
_PAIRS = np.frombuffer("".join(f"{k:02d}" for k in range(100)).encode(), np.uint8).copy()
_BLOCK_VALUES = 100_000  # [estimate] ~3 ms of work a block: a thread's start-up is ~0.1 ms


@njit(cache=True, inline="always")
def _two_product(a: float, b: float) -> tuple[float, float]:
    """(p, e) with p + e == a * b exactly (Dekker 1971), without a fused multiply-add."""
    p = a * b
    c = _SPLIT * a
    ah = c - (c - a)
    al = a - ah
    c = _SPLIT * b
    bh = c - (c - b)
    bl = b - bh
    e = ((ah * bh - p) + ah * bl + al * bh) + al * bl
    return p, e


@njit(cache=True, inline="always")
def _round_digits(a: float, s: int) -> tuple[int, bool]:
    """round(a * 10**s) to the nearest integer for 0 <= s <= 44, and whether it is decisive."""
    if s <= 22:
        # Most values: the rounded product p = fl(a 10**s) is within 2**-20 of the exact one
        # (10**s is exact; p < 1e10 < 2**34), so p rounds as the exact product does unless its
        # fraction lies within _FAST_TOL of one half.
        p = a * _POW10[s]
        if p < 1e10:
            d0 = np.floor(p)
            f = p - d0
            if abs(f - 0.5) > _FAST_TOL:
                return int(d0) + (1 if f > 0.5 else 0), True
        hi, lo = _two_product(a, _POW10[s])
        rest = lo
    else:
        h1, l1 = _two_product(a, 1e22)
        t2 = _POW10[s - 22]
        hi, l2 = _two_product(h1, t2)
        h3, l3 = _two_product(l1, t2)
        rest = l2 + (h3 + l3)
    d0 = np.floor(hi)
    f = (hi - d0) + rest
    k = np.floor(f)
    d0 += k
    f -= k
    if abs(f - 0.5) < _TIE_TOL:
        return 0, False
    return int(d0) + (1 if f > 0.5 else 0), True


@njit(cache=True, inline="always")
def _put_digits(out: np.ndarray, end: int, d: uint64, n: int) -> None:
    """The n lowest decimal digits of d at out[end - n:end], two at a time from the end."""
    i = end
    while n >= 2:
        q = d // uint64(100)
        r = d - q * uint64(100)
        out[i - 1] = _PAIRS[2 * r + 1]
        out[i - 2] = _PAIRS[2 * r]
        i -= 2
        n -= 2
        d = q
    if n:
        out[i - 1] = uint64(48) + d % uint64(10)


@njit(cache=True, inline="always")
def _format_one(x: float, out: np.ndarray, pos: int) -> int:
    """Write ``'%.10g' % x`` at ``out[pos:]``; the new position, or -1 to leave x to Python."""
    if x != x or x - x != 0.0:  # NaN or infinity
        return -1
    if x == 0.0:
        if np.signbit(x):
            out[pos] = 45  # "-"
            pos += 1
        out[pos] = 48  # "0"
        return pos + 1
    a = abs(x)
    if a < 1e-35 or a >= 1e9:
        return -1
    # Decimal exponent e (10**e <= a < 10**(e+1)) from the binary one (never above it, at
    # most one below), then checked against the table. A table entry an ulp off can only
    # err for an a that rounds up to 10**(e+1) at either exponent: the same digits. The
    # digit count below fixes an e one too low (an e too high would lose a digit).
    e = int(np.floor((math.frexp(a)[1] - 1) * 0.30102999566398120))
    if a >= _POW10F[e + 38]:  # 10**(e + 1)
        e += 1
    d = 0
    for _ in range(3):
        s = 9 - e
        if s < 0 or s > 44:
            return -1
        d, ok = _round_digits(a, s)
        if not ok:
            return -1
        if d >= 10000000000:
            e += 1
        elif d < 1000000000:
            e -= 1
        else:
            break
    else:
        return -1
    u = uint64(d)
    nd = 10  # significant digits left once trailing zeros go
    while nd > 1:
        q = u // uint64(10)
        if u - q * uint64(10) != uint64(0):
            break
        u = q
        nd -= 1
    if x < 0:
        out[pos] = 45
        pos += 1
    if -4 <= e < 10:
        if e >= 0:
            if nd > e + 1:  # integer part, point, fraction
                end = pos + nd + 1
                _put_digits(out, end, u, nd - e - 1)
                out[pos + e + 1] = 46
                _put_digits(out, pos + e + 1, u // _POW10U[nd - e - 1], e + 1)
            else:  # an integer: its digits, then the zeros stripped above
                end = pos + e + 1
                for i in range(nd, e + 1):
                    out[pos + i] = 48
                _put_digits(out, pos + nd, u, nd)
            return end
        out[pos] = 48
        out[pos + 1] = 46
        pos += 2
        for _ in range(-e - 1):
            out[pos] = 48
            pos += 1
        _put_digits(out, pos + nd, u, nd)
        return pos + nd
    if nd > 1:
        out[pos + 1] = 46
        _put_digits(out, pos + nd + 1, u, nd - 1)
        out[pos] = uint64(48) + u // _POW10U[nd - 1]
        pos += nd + 1
    else:
        out[pos] = uint64(48) + u
        pos += 1
    out[pos] = 101  # "e"
    out[pos + 1] = 45 if e < 0 else 43
    pos += 2
    ae = abs(e)
    if ae >= 100:
        out[pos] = 48 + ae // 100
        pos += 1
    out[pos] = 48 + (ae // 10) % 10
    out[pos + 1] = 48 + ae % 10
    return pos + 2


@njit(cache=True, nogil=True)
def _format_table(data: np.ndarray, out: np.ndarray, left: np.ndarray) -> tuple[int, int]:
    """Rows of ``data`` as CSV bytes into ``out``; values it leaves to Python are recorded in
    ``left`` as (flat index, byte position) pairs. Returns (bytes written, values left)."""
    pos = 0
    n_left = 0
    rows, cols = data.shape
    for r in range(rows):
        for c in range(cols):
            new = _format_one(data[r, c], out, pos)
            if new < 0:
                left[n_left, 0] = r * cols + c
                left[n_left, 1] = pos
                n_left += 1
            else:
                pos = new
            out[pos] = 44 if c + 1 < cols else 10  # "," or newline
            pos += 1
    return pos, n_left


def _block(data: np.ndarray) -> bytes | memoryview:
    """One block of rows as bytes: the kernel's, with the values it left to Python."""
    out = np.empty(data.size * _MAX_CHARS + data.shape[0], np.uint8)
    left = np.empty((data.size, 2), np.int64)
    n, n_left = _format_table(data, out, left)
    if n_left == 0:
        return memoryview(out[:n])
    flat = data.ravel()
    pieces, start = [], 0
    for index, pos in left[:n_left]:
        pieces.append(out[start:pos].tobytes())
        pieces.append(b"%.10g" % flat[index])  # printf semantics are the point
        start = pos
    pieces.append(out[start:n].tobytes())
    return b"".join(pieces)


def _cores() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # not on Linux
        return os.cpu_count() or 1


def format_rows_chunks(data: np.ndarray, prefix: bytes = b"") -> Iterator[bytes | memoryview]:
    """The rows of a table as ``np.savetxt(fmt="%.10g", delimiter=",")`` writes them, as ASCII
    bytes in order, block by block, as they are ready.

    A table of more than :data:`_BLOCK_VALUES` values is cut into blocks of rows formatted
    by a pool of threads (one per core; the kernel releases the GIL) while the caller takes
    the finished ones: a file can be written while the rest is formatted
    (:func:`biobalance.io.atomic.atomic_write` takes the chunks), which hides the disk's
    write time even on one core.

    Parameters
    ----------
    data : numpy.ndarray, shape (n_rows, n_columns)
        The values.
    prefix : bytes, optional
        Bytes to yield first (a header line).

    Yields
    ------
    bytes or memoryview
        ``prefix``, then the rows' ASCII bytes, block after block: one line per row, values
        joined by ``,``, each ``'%.10g' % value``, every line ending in a newline (nothing
        for no rows).
    """
    data = np.ascontiguousarray(data, dtype=np.float64)
    if data.ndim != 2:
        raise ValueError("format_rows needs a 2-D array")
    yield prefix
    blocks = max(1, -(-data.size // _BLOCK_VALUES))
    if blocks == 1:
        yield _block(data)
        return
    cuts = np.linspace(0, data.shape[0], blocks + 1).astype(int)
    with ThreadPoolExecutor(min(_cores(), blocks)) as pool:
        futures = [pool.submit(_block, data[a:b]) for a, b in itertools.pairwise(cuts)]
        try:
            for f in futures:
                yield f.result()
        finally:
            for f in futures:  # an abandoned write: start no more blocks
                f.cancel()


def format_rows(data: np.ndarray) -> str:
    """The rows of a table as ``np.savetxt(fmt="%.10g", delimiter=",")`` writes them.

    Parameters
    ----------
    data : numpy.ndarray, shape (n_rows, n_columns)
        The values.

    Returns
    -------
    str
        One line per row, values joined by ``,``, each ``'%.10g' % value``, every line ending
        in a newline (empty for no rows): :func:`format_rows_chunks`, joined and decoded.
    """
    return b"".join(format_rows_chunks(data)).decode("ascii")
