"""Regenerate Fig. 7 of the NOTC paper: disturbance torques on the motors, CT (no NOTC).

Usage: python experiments/fig07.py [--out DIR]   (writes DIR/fig07.png, default out/figures)
"""

import sys

from notc_pin.apps.reproduce import figure_main

if __name__ == "__main__":
    sys.exit(figure_main(7))
