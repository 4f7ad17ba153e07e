"""Process the shipped four-bar video end to end: tracks.csv, model.json, recording.rrd.

A crank-rocker four-bar linkage (ground 0, crank 1, coupler 2, rocker 3): a closed
chain of four rotational links with one degree of freedom.

Usage: python pipelines/four_bar.py [-o OUTDIR]   (default out/four_bar)
"""

import sys

from _common import main

if __name__ == "__main__":
    sys.exit(main("four_bar", growth=False))
