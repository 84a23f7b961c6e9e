#!/usr/bin/env bash
# Mutation testing of the core modules against their fast unit tests (not part of CI).
#
#   tools/mutation.sh              # every core module of [tool.mutmut] in pyproject.toml
#   tools/mutation.sh models/gears # one module (a path below src/notc_pin, without .py)
#
# Runs `mutmut run` in a copy of the tree (mutmut's mutants/ folder), then prints the score per
# module: killed / checked, where checked counts every mutant that was run or had no test to run
# (a mutant no test covers counts as surviving; skipped and unchecked ones are left out), and
# the mutants not killed, to inspect with `mutmut show NAME`. Needs the test extra
# (`pip install -e '.[test]'`).
set -euo pipefail
cd "$(dirname "$0")/.."
py=${PYTHON:-.venv/bin/python}
export OPENBLAS_NUM_THREADS=${OPENBLAS_NUM_THREADS:-1}  # small matrices: threads only cost time
args=()
if [ $# -gt 0 ]; then
  for m in "$@"; do args+=("notc_pin.${m//\//.}.*"); done
fi
"$py" -m mutmut run --max-children "${JOBS:-2}" "${args[@]}" >/dev/null 2>&1 || true
"$py" -m mutmut results --all true 2>/dev/null | "$py" -c '
import collections, re, sys
score = collections.defaultdict(collections.Counter)
survivors = collections.defaultdict(list)
left_out = ("skipped", "not checked", "check was interrupted by user")
for line in sys.stdin:
    m = re.match(r"\s*(\S+)__mutmut_\d+: (\w[\w ]*)", line)
    if not m:
        continue
    name, status = line.split(":")[0].strip(), m.group(2).strip()
    module = ".".join(m.group(1).split(".")[:-1])
    score[module][status] += 1
    if status not in ("killed", *left_out):
        survivors[module].append(f"{name} ({status})")
head = ("killed", "survived", "no tests", "timeout", "checked", "score")
print(f"{'module':40s} " + " ".join(f"{h:>8s}" for h in head))
for module in sorted(score):
    c = score[module]
    counted = sum(n for status, n in c.items() if status not in left_out)
    pct = 100.0 * c["killed"] / counted if counted else float("nan")
    cells = [c["killed"], c["survived"], c["no tests"], c["timeout"], counted]
    print(f"{module:40s} " + " ".join(f"{n:8d}" for n in cells) + f" {pct:8.1f} %")
for module in sorted(survivors):
    print(f"\nsurviving in {module}:")
    for s in survivors[module]:
        print(f"  {s}")
'
