"""The batch's summary: one row per video, written as ``OUTDIR/summary.csv`` and
``OUTDIR/summary.md`` (atomically, rewritten as each video finishes)."""

from __future__ import annotations

import csv
import io
import os
from dataclasses import asdict, dataclass, fields
from pathlib import Path

from vision_artic.core.model import KinematicModel
from vision_artic.io.atomic import write_text_atomic

#: The columns of summary.csv, in order.
COLUMNS = ("video", "status", "parts", "links", "types", "dof", "frames", "seconds", "error")

#: A row's status: processed in this run; outputs already complete, skipped; bad input
#: (the error names the file and what is wrong); an internal error or a worker lost too
#: often; not finished yet (a summary written mid-run); stopped by Ctrl-C.
STATUSES = ("done", "done (cached)", "error", "failed", "pending", "cancelled")
#: The statuses of a video whose outputs are complete.
DONE = ("done", "done (cached)")


@dataclass
class SummaryRow:
    """One video's line of the summary.

    Attributes
    ----------
    video : str
        The input (absolute path).
    status : str
        One of :data:`STATUSES`.
    parts, links : int or None
        Number of parts (``camera`` included) and links of the model.
    types : str
        The links' types in the model's order, joined by ``;``.
    dof : int or None
        The mechanism's number of independent degrees of freedom (:attr:`KinematicModel.dof`:
        the sum of the links' latent dimensions for a tree, fewer when loops close).
    frames : int or None
        Frames of the video (as its header announces).
    seconds : float or None
        Wall time spent on the video, seconds.
    error : str
        Why it is not done (one line), else empty.
    name : str
        The video's output folder under OUTDIR (not a column of summary.csv; summary.md
        links it).
    """

    video: str
    status: str = "pending"
    parts: int | None = None
    links: int | None = None
    types: str = ""
    dof: int | None = None
    frames: int | None = None
    seconds: float | None = None
    error: str = ""
    name: str = ""

    @classmethod
    def from_model(cls, video: str, name: str, model: KinematicModel, frames: int | None,
                   seconds: float) -> SummaryRow:
        """The row of a video processed into ``model`` in folder ``name``."""
        return cls(video, "done", len(model.parts), len(model.links),
                   ";".join(lk.type for lk in model.links),
                   int(model.dof), frames, round(seconds, 2), name=name)

    @classmethod
    def from_dict(cls, d: dict) -> SummaryRow:
        """The row of :meth:`to_dict`'s dictionary (unknown keys ignored)."""
        return cls(**{f.name: d[f.name] for f in fields(cls) if f.name in d})

    def to_dict(self) -> dict:
        """The row as a JSON-ready dictionary (:data:`COLUMNS` and ``name``)."""
        return asdict(self)


def _cell(value: object) -> str:
    return "" if value is None else str(value)


def summary_csv(rows: list[SummaryRow]) -> str:
    """The text of summary.csv: the header :data:`COLUMNS`, one line per row (empty cells
    for unknown numbers)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(COLUMNS)
    for r in rows:
        d = r.to_dict()
        w.writerow([_cell(d[c]) for c in COLUMNS])
    return buf.getvalue()


def summary_markdown(rows: list[SummaryRow], outdir: str | os.PathLike) -> str:
    """The text of summary.md: a count of the videos by status and the rows as a table,
    each with a link to its output folder (relative to ``outdir``)."""
    counts = {s: sum(r.status == s for r in rows) for s in STATUSES}
    head = ", ".join(f"{n} {s}" for s, n in counts.items() if n)
    lines = [f"# Batch {outdir}", "", f"{len(rows)} videos: {head}.", "",
             "| " + " | ".join((*COLUMNS, "outputs")) + " |", "|" + "---|" * (len(COLUMNS) + 1)]
    for r in rows:
        d = r.to_dict()
        cells = [_cell(d[c]).replace("|", "\\|") for c in COLUMNS]
        cells.append(f"[{r.name}/]({r.name}/)" if r.name else "")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def write_summary(outdir: str | os.PathLike, rows: list[SummaryRow]) -> None:
    """Write ``outdir/summary.csv`` and ``outdir/summary.md``, each atomically."""
    outdir = Path(outdir)
    write_text_atomic(outdir / "summary.csv", summary_csv(rows))
    write_text_atomic(outdir / "summary.md", summary_markdown(rows, outdir))
