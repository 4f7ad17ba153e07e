"""``vision-artic export MODEL.json -o OBJECT.urdf``: a model as URDF."""

from __future__ import annotations

import argparse
from collections import Counter
from pathlib import Path


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "export", help="a model as URDF",
        description="Write MODEL.json as a URDF robot: a link per part (named by its id, its "
                    "frame the part frame), a joint <parent>__<child> per link: rotational "
                    "-> revolute, prismatic -> prismatic, rigid -> fixed; an LLE/GP link "
                    "becomes the revolute, prismatic or planar joint that explains its "
                    "observations within twice its own error, else a fixed joint at its "
                    "median configuration (an XML comment and a warning say which).")
    p.add_argument("model", metavar="MODEL.json", help="model file written by learn")
    p.add_argument("-o", "--output", required=True, metavar="OBJECT.urdf",
                   help="URDF file to write (atomically)")
    p.add_argument("--name", help="the robot's name (default: the output file's stem)")


def run(args: argparse.Namespace) -> int:
    from vision_artic.export.urdf_model import urdf_model
    from vision_artic.io.model_file import read_model
    from vision_artic.io.urdf import write_urdf

    output = Path(args.output)
    urdf = urdf_model(read_model(args.model), args.name or output.stem)
    write_urdf(output, urdf)
    types = Counter(j.type for j in urdf.joints)
    print(f"wrote {output}: {len(urdf.links)} links, joints "
          + ", ".join(f"{t} {n}" for t, n in sorted(types.items())))
    return 0
