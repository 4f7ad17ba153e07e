"""Process the shipped lamp head (a ball joint: spherical) video end to end:
tracks.csv, model.json, recording.rrd.

Usage: python pipelines/lamp_head.py [-o OUTDIR]   (default out/lamp_head)
"""

import sys

from _common import main

if __name__ == "__main__":
    sys.exit(main("lamp_head", growth=False))
