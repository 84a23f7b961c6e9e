"""Panda (finger joints locked): CT vs CT + NOTC with every link 20 % heavier than modelled, a 1 kg payload attaching at
t = 5 s and joint friction. Writes results, OUT/panda_errors.png and OUT/panda_table.md.

Usage: python experiments/ndof_panda.py [--out DIR] [--learning-rate A] [--hidden H] [--inputs ...]
"""

import sys

from notc_pin.apps.ndof import RICH_INPUTS, main
from notc_pin.scenarios.scenario import NOTCConfig

NOTC = NOTCConfig(hidden=20, learning_rate=0.004, inputs=RICH_INPUTS, normalise="reference")

if __name__ == "__main__":
    sys.exit(main("panda", NOTC))
