"""Progress bars: on a terminal only, unless asked for or asked away.

``progress`` everywhere in the package is ``True`` (a bar when standard error is a terminal,
the default), ``False`` (never: ``-q``) or ``"always"`` (also into a file or pipe: ``-v``).
"""

from __future__ import annotations

from typing import Literal

Progress = bool | Literal["always"]


def progress_bar(total: int | None, desc: str, unit: str, progress: Progress = True,
                 initial: int = 0):
    """A tqdm bar labelled ``desc`` (e.g. ``"helix 2/14"``), shown per ``progress``."""
    from tqdm import tqdm

    disable = True if progress is False else (False if progress == "always" else None)
    # on a terminal the bar goes when done; asked for elsewhere (a log), its last state stays
    return tqdm(total=total, initial=initial, desc=desc, unit=unit, disable=disable,
                leave=progress == "always", dynamic_ncols=True)


__all__ = ["Progress", "progress_bar"]
