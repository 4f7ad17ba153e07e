"""Progress bars of the long loops (tracking, calibration, live): tqdm on stderr."""

from __future__ import annotations

import sys
from typing import Any


def frame_bar(desc: str, total: int | None, enabled: bool | None = None) -> Any | None:
    """A tqdm bar over frames on stderr, or None when off.

    Parameters
    ----------
    desc : str
        The bar's label (the command).
    total : int or None
        Frames expected (None: unknown, e.g. a camera).
    enabled : bool or None
        On or off; None: on only when stderr is a terminal.
    """
    if enabled is None:
        enabled = sys.stderr.isatty()
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, unit="frame", desc=desc, file=sys.stderr, dynamic_ncols=True)
