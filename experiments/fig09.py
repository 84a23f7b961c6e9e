"""Regenerate Fig. 9 of the NOTC paper: PD + FFC outputs, CT (before adding NOTC).

Usage: python experiments/fig09.py [--out DIR]   (writes DIR/fig09.png, default out/figures)
"""

import sys

from notc_pin.apps.reproduce import figure_main

if __name__ == "__main__":
    sys.exit(figure_main(9))
