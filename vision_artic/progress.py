"""Progress bars of the long loops (tracking, calibration, live, batch): tqdm on stderr."""

from __future__ import annotations

import sys
from typing import Any


def frame_bar(desc: str, total: int | None, enabled: bool | None = None, *,
              unit: str = "frame", initial: int = 0) -> Any | None:
    """A tqdm bar over frames (or other ``unit``) on stderr, or None when off.

    Parameters
    ----------
    desc : str
        The bar's label (the command).
    total : int or None
        Frames expected (None: unknown, e.g. a camera).
    enabled : bool or None
        On or off; None: on only when stderr is a terminal.
    unit : str
        What is counted.
    initial : int
        Counted already (e.g. videos a resumed batch skips).
    """
    if enabled is None:
        enabled = sys.stderr.isatty()
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, unit=unit, desc=desc, file=sys.stderr,
                dynamic_ncols=True)
