"""Regenerate Fig. 8 of the NOTC paper: disturbance torques on the motors, CT + NOTC.

Usage: python experiments/fig08.py [--out DIR]   (writes DIR/fig08.png, default out/figures)
"""

import sys

from notc_pin.apps.reproduce import figure_main

if __name__ == "__main__":
    sys.exit(figure_main(8))
