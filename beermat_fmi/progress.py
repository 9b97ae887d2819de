"""Progress of long work on the terminal: tqdm bars on stderr, shown only when stderr is a terminal.

stdout stays data (tables, JSON); the CLI's -q silences the bars with the notes.
"""

from __future__ import annotations

import contextlib
import shutil
import sys

from tqdm import tqdm

SILENCED = [False]        # the CLI's -q


def shown() -> bool:
    """Whether bars are drawn: stderr is a terminal and -q was not given."""
    return not SILENCED[0] and sys.stderr.isatty()


def bar(iterable=None, *, desc: str, total: int | None = None, unit: str = "it") -> tqdm:
    """A tqdm bar on stderr (a no-op bar when not shown); removed from the screen when done."""
    size = shutil.get_terminal_size()        # 80 x 24 where a terminal reports 0 x 0 (tqdm then draws nothing)
    return tqdm(iterable, total=total, desc=desc, unit=unit, file=sys.stderr, leave=False, disable=not shown(),
                ncols=size.columns, nrows=size.lines)


@contextlib.contextmanager
def ipopt_iterations(desc: str):
    """Count the IPOPT iterations of the trajectory fits (beermat_fmi.fits.shooting) run inside the block."""
    from beermat_fmi.fits import shooting
    with bar(desc=desc, unit="iter") as b:
        shooting.ON_ITERATION[0] = b.update
        try:
            yield b
        finally:
            shooting.ON_ITERATION[0] = None
