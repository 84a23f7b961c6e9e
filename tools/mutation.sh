#!/usr/bin/env bash
# Mutation testing of the core modules against their fast unit tests (not part of CI).
#
#   tools/mutation.sh              # every core module of [tool.mutmut] in pyproject.toml
#   tools/mutation.sh models/gears # one module (a path below src/notc_pin, without .py)
#
# Runs `mutmut run` in a copy of the tree (mutmut's mutants/ folder), then prints the score per
# module: killed / (killed + survived + timed out), and the surviving mutants to inspect with
# `mutmut show NAME`. Needs the test extra (`pip install -e '.[test]'`).
set -euo pipefail
cd "$(dirname "$0")/.."
py=${PYTHON:-.venv/bin/python}
args=()
if [ $# -gt 0 ]; then
  for m in "$@"; do args+=("notc_pin.${m//\//.}.*"); done
fi
"$py" -m mutmut run --max-children "${JOBS:-2}" "${args[@]}" >/dev/null 2>&1 || true
"$py" -m mutmut results --all true 2>/dev/null | "$py" -c '
import collections, re, sys
score = collections.defaultdict(collections.Counter)
survivors = collections.defaultdict(list)
for line in sys.stdin:
    m = re.match(r"\s*(\S+)__mutmut_\d+: (\w[\w ]*)", line)
    if not m:
        continue
    name, status = line.split(":")[0].strip(), m.group(2).strip()
    module = ".".join(m.group(1).split(".")[:-1])
    score[module][status] += 1
    if status != "killed":
        survivors[module].append(f"{name} ({status})")
print(f"{'module':40s} {'killed':>7s} {'total':>6s} {'score':>7s}")
for module in sorted(score):
    c = score[module]
    counted = c["killed"] + c["survived"] + c["timeout"]
    pct = 100.0 * c["killed"] / counted if counted else float("nan")
    print(f"{module:40s} {c['killed']:7d} {counted:6d} {pct:6.1f} %")
for module in sorted(survivors):
    print(f"\nsurviving in {module}:")
    for s in survivors[module]:
        print(f"  {s}")
'
