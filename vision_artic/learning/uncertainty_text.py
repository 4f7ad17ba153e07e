"""Error bars and type margins of a learned model in words, for the terminal and the
live guidance: one line per link, the 95% radii in degrees and millimetres."""

from __future__ import annotations

import math

from vision_artic.core.candidates import is_close_call


def error_bar_lines(rows: list) -> str:
    """Lines of :func:`~vision_artic.learning.uncertainty.error_bar_check` results of rows
    (:class:`~vision_artic.learning.evaluate.LinkEvaluation`), e.g. ``p0-p1: within
    the error bars (axis 0.3° of ±0.9°, hinge 2.1 mm of ±4.0 mm)``; "" if none."""
    lines = []
    names = dict((k, w) for k, w, _ in _WORDS)
    units = dict((k, u) for k, _, u in _WORDS)
    for r in rows:
        bars = r.error_bars
        if not bars:
            continue
        verdict = ("within the error bars" if r.within_error_bars
                   else "OUTSIDE the error bars (a changed mechanism, or a bias of the tracks)")
        parts = []
        for k, b in bars.items():
            scale = 1000.0 if k == "pitch" else 1.0
            parts.append(f"{names.get(k, k)} {_num(scale * b['observed'])}{units.get(k, '')} "
                         f"of ±{_num(scale * b['predicted'])}{units.get(k, '')}")
        lines.append(f"  {r.parent}-{r.child}: {verdict} ({', '.join(parts)})")
    return "\n".join(["against the model's 95% error bars:", *lines]) if lines else ""


# ---- words -----------------------------------------------------------------------------
#: Printed name and unit of each key.
_WORDS = (("axis_deg", "axis", "°"), ("center_mm", "hinge", " mm"),
          ("pitch", "pitch", " mm/rad"), ("position_mm", "position", " mm"),
          ("orientation_deg", "orientation", "°"))


def format_uncertainty(link: object) -> str:
    """One line of a link's 95% error bars and type margin, e.g. ``axis ±0.4°, hinge
    ±3 mm, type margin 5.2 SE``; "" when it has neither. ``link``: a
    :class:`~vision_artic.core.model.Link` (``uncertainty``, ``margin_se``)."""
    unc = getattr(link, "uncertainty", None) or {}
    parts = []
    for key, word, unit in _WORDS:
        v = unc.get(f"{key}_95")
        if v is None:
            continue
        if key == "pitch":
            v = 1000.0 * v
        parts.append(f"{word} ±{_num(v)}{unit}")
    rng = unc.get("range_95")
    units = getattr(getattr(link, "model", None), "latent_units", ())
    if rng and units and all(x is not None for x in rng):
        conv = ["°" if u == "rad" else " mm" if u == "m" else "" for u in units]
        vals = [math.degrees(x) if u == "rad" else 1000.0 * x if u == "m" else x
                for x, u in zip(rng, units, strict=False)]
        parts.append("range ±" + "/".join(f"{_num(v)}{c}" for v, c in
                                          zip(vals, conv, strict=False)))
    margin = getattr(link, "margin_se", None)
    if margin is not None:
        m = f"type margin {margin:.1f} SE"
        parts.append(m + (" (close call)" if is_close_call(margin) else ""))
    return ", ".join(parts)


def uncertainty_summary(model: object) -> str:
    """One line per link of a KinematicModel with error bars or a margin: ``error bars
    (95%) p0-p1 rotational: axis ±0.4°, hinge ±3 mm, type margin 5.2 SE``; "" if none."""
    lines = [f"  {lk.name} {lk.type}: {text}" for lk in model.links
             if (text := format_uncertainty(lk))]
    return "\n".join(["error bars (95%):", *lines]) if lines else ""


def print_uncertainty(model: object) -> None:
    """Print :func:`uncertainty_summary` of a model on stdout, if it has any."""
    text = uncertainty_summary(model)
    if text:
        print(text)


def print_error_bar_check(rows: list) -> None:
    """Print :func:`error_bar_lines` of evaluate rows on stdout, if any."""
    text = error_bar_lines(rows)
    if text:
        print(text)


def _num(v: float) -> str:
    return f"{v:.2g}" if abs(v) < 1 else f"{v:.1f}" if abs(v) < 10 else f"{v:.0f}"
