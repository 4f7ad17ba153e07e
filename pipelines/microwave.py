"""Process the shipped microwave video end to end: tracks.csv, model.json, recording.rrd.

Usage: python pipelines/microwave.py [-o OUTDIR]   (default out/microwave)
"""

import sys

from _common import main

if __name__ == "__main__":
    sys.exit(main("microwave", growth=False))
