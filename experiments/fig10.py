"""Regenerate Fig. 10 of the NOTC paper: PD + FFC outputs, CT + NOTC.

Usage: python experiments/fig10.py [--out DIR]   (writes DIR/fig10.png, default out/figures)
"""

import sys

from notc_pin.apps.reproduce import figure_main

if __name__ == "__main__":
    sys.exit(figure_main(10))
