"""Process the shipped yard stick video end to end: tracks.csv, model.json, recording.rrd.

Usage: python pipelines/yard_stick.py [-o OUTDIR]   (default out/yard_stick)
"""

import sys

from _common import main

if __name__ == "__main__":
    sys.exit(main("yard_stick", growth=False))
