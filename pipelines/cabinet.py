"""Process the shipped cabinet video end to end: tracks.csv, model.json, recording.rrd.

Usage: python pipelines/cabinet.py [-o OUTDIR]   (default out/cabinet)
"""

import sys

from _common import main

if __name__ == "__main__":
    sys.exit(main("cabinet", growth=False))
