"""Process the shipped valve wheel (a screw: helical) video end to end:
tracks.csv, model.json, recording.rrd.

Usage: python pipelines/valve.py [-o OUTDIR]   (default out/valve)
"""

import sys

from _common import main

if __name__ == "__main__":
    sys.exit(main("valve", growth=False))
