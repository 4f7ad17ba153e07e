"""What changed between two models learned live, as lines for the terminal.

Part ids (``p0``, ``p1``, ...) are renumbered by every learn, so parts are compared by
their markers (``camera`` for a static camera's part) and links by the markers of
their two parts.
"""

from __future__ import annotations

from vision_artic.core.model import KinematicModel

Part = tuple[int, ...]


def _part_key(model: KinematicModel, pid: str) -> Part:
    return tuple(sorted(int(m) for m in model.markers.get(pid, [])))


def _part_text(part: Part) -> str:
    return "camera" if not part else "{" + ",".join(map(str, part)) + "}"


def model_signature(model: KinematicModel) -> tuple[frozenset[Part], dict[frozenset, str]]:
    """(the parts by their markers, each link's ``type/dof`` by its two parts)."""
    parts = frozenset(_part_key(model, p) for p in model.parts)
    links = {frozenset((_part_key(model, lk.parent), _part_key(model, lk.child))):
             f"{lk.type} ({lk.dof} DOF)" for lk in model.links}
    return parts, links


def _link_text(pair: frozenset) -> str:
    return "-".join(_part_text(p) for p in sorted(pair))


def describe_model(model: KinematicModel) -> str:
    """One line: the parts and each link's type."""
    parts, links = model_signature(model)
    body = ", ".join(f"{_link_text(k)} {v}" for k, v in sorted(links.items(),
                                                               key=lambda kv: _link_text(kv[0])))
    return f"{len(parts)} parts, links: {body or 'none'}"


def model_changes(before: KinematicModel | None, after: KinematicModel) -> list[str]:
    """Lines saying how ``after`` differs from ``before`` in structure (parts, tree) and
    joint types; the whole model when there was none before; empty when the same."""
    if before is None:
        return [f"first model: {describe_model(after)}"]
    parts0, links0 = model_signature(before)
    parts1, links1 = model_signature(after)
    out = []
    if parts0 != parts1 or set(links0) != set(links1):
        out.append(f"structure changed: {describe_model(after)}")
        return out
    for pair in sorted(links1, key=_link_text):
        if links0[pair] != links1[pair]:
            out.append(f"link {_link_text(pair)}: {links0[pair]} -> {links1[pair]}")
    return out
