"""Process the shipped table on floor video end to end: tracks.csv, model.json, recording.rrd.

Usage: python pipelines/table_on_floor.py [-o OUTDIR]   (default out/table_on_floor)
"""

import sys

from _common import main

if __name__ == "__main__":
    sys.exit(main("table_on_floor", growth=True))
