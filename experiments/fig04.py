"""Regenerate Fig. 4 of the NOTC paper: motor positions and errors, CT with structured uncertainty.

Usage: python experiments/fig04.py [--out DIR]   (writes DIR/fig04.png, default out/figures)
"""

import sys

from notc_pin.apps.reproduce import figure_main

if __name__ == "__main__":
    sys.exit(figure_main(4))
