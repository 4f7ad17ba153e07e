"""Process the shipped garage door video end to end: tracks.csv, model.json, recording.rrd.

Usage: python pipelines/garage_door.py [-o OUTDIR]   (default out/garage_door)
"""

import sys

from _common import main

if __name__ == "__main__":
    sys.exit(main("garage_door", growth=False))
