"""UR5: CT vs CT + NOTC with every link 20 % heavier than modelled, a 1 kg payload attaching at
t = 5 s and joint friction. Writes results, OUT/ur5_errors.png and OUT/ur5_table.md.

Usage: python experiments/ndof_ur5.py [--out DIR] [--learning-rate A] [--hidden H] [--inputs ...]
"""

import sys

from notc_pin.apps.ndof import main

if __name__ == "__main__":
    sys.exit(main("ur5"))
