"""Regenerate Fig. 5 of the NOTC paper: motor positions and errors, CT with structured uncertainty and the 2 N m step at 5 s.

Usage: python experiments/fig05.py [--out DIR]   (writes DIR/fig05.png, default out/figures)
"""

import sys

from notc_pin.apps.reproduce import figure_main

if __name__ == "__main__":
    sys.exit(figure_main(5))
