"""Compare a learned model with a scene's ground truth (``ground_truth.json``)."""

from __future__ import annotations

from vision_artic.core.model import KinematicModel


def compare_with_truth(model: KinematicModel, gt: dict) -> list[str]:
    """Differences between the learned structure and the ground truth (empty if none).

    Parts are compared by their marker sets; a part without markers (a static camera)
    is not one of the scene's and is left out, with its links. Links are matched by the
    marker sets of their parts, in either direction; types are compared with the type
    the learner should select (``gt["links"][i]["type"]``). A closed chain is compared as
    a graph: which of a loop's links the learner marks as closing it is its choice, so
    every link of the truth (tree or loop) must be a link of the model and no link of
    the model may be missing from the truth; the model's ``dof`` must be the truth's
    (the mechanism's for a closed chain).
    """
    part_markers = {p: frozenset(model.markers[p]) for p in model.parts if model.markers[p]}
    gt_parts = {p["name"]: frozenset(p["markers"]) for p in gt["parts"]}
    problems = []
    if sorted(map(sorted, part_markers.values())) != sorted(map(sorted, gt_parts.values())):
        problems.append(f"parts {sorted(map(sorted, part_markers.values()))} != truth "
                        f"{sorted(map(sorted, gt_parts.values()))}")
        return problems
    learned = {frozenset([part_markers[lk.parent], part_markers[lk.child]]): (lk.type, lk.dof)
               for lk in model.links if lk.parent in part_markers and lk.child in part_markers}
    for lk in gt["links"]:
        key = frozenset([gt_parts[lk["parent"]], gt_parts[lk["child"]]])
        want = (lk["type"], lk["dof"])
        got = learned.get(key)
        if got is None:
            problems.append(f"link {lk['parent']}-{lk['child']} missing from the tree")
        elif got != want:
            problems.append(f"link {lk['parent']}-{lk['child']}: {got[0]} dof {got[1]}, "
                            f"truth {want[0]} dof {want[1]}")
    truth_keys = {frozenset([gt_parts[lk["parent"]], gt_parts[lk["child"]]]) for lk in gt["links"]}
    name = {v: k for k, v in part_markers.items()}
    for key in learned:
        if key not in truth_keys:
            a, b = sorted(key, key=min)
            problems.append(f"link {name[a]}-{name[b]} (markers {sorted(a)}-{sorted(b)}) "
                            "is not in the truth")
    if "dof" in gt and model.dof != gt["dof"]:
        problems.append(f"mechanism dof {model.dof}, truth {gt['dof']}")
    return problems
