"""Regenerate Fig. 6 of the NOTC paper: motor positions and errors, CT + NOTC with both uncertainties.

Usage: python experiments/fig06.py [--out DIR]   (writes DIR/fig06.png, default out/figures)
"""

import sys

from notc_pin.apps.reproduce import figure_main

if __name__ == "__main__":
    sys.exit(figure_main(6))
