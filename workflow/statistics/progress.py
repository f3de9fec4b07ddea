"""The progress bar of ``entrain stats`` over the written times it reads (tqdm, on stderr).

Shown only on a terminal (stderr a TTY) and not with ``--quiet``, and only
once reading has taken a second (tqdm's ``delay``): a short run prints no bar.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterable, Iterator

__all__ = ["progress_bar"]

DELAY_S = 1.0
"""Seconds before the bar appears: a short run shows none."""


def progress_bar(description: str, quiet: bool = False, stream=None) -> Callable[[Iterable[str]], Iterator[str]]:
    """A wrapper of an iterable (the written times) that draws a bar on ``stream`` (stderr)."""
    stream = sys.stderr if stream is None else stream
    shown = not quiet and hasattr(stream, "isatty") and stream.isatty()

    def wrap(items: Iterable[str]) -> Iterator[str]:
        if not shown:
            yield from items
            return
        from tqdm import tqdm  # deferred: tqdm, only where a progress bar is shown

        items = list(items)
        yield from tqdm(items, desc=description, unit="time", file=stream, delay=DELAY_S, leave=False,
                        dynamic_ncols=True, mininterval=0.2)

    return wrap
