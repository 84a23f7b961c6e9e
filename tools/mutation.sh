#!/usr/bin/env bash
# Mutation testing of the core modules against their fast unit tests (not part of CI).
#
#   tools/mutation.sh              # every core module of [tool.mutmut] in pyproject.toml
#   tools/mutation.sh models/gears # one module (a path below src/notc_pin, without .py)
#   tools/mutation.sh sim/plant sim/friction   # several modules
#
# With module arguments only those files are mutated: `only_mutate` of [tool.mutmut] is set to
# them in pyproject.toml for the run (restored on exit, also on failure or Ctrl-C), so mutmut does
# not first write the mutants of every core module. Each mutant runs only the tests of the
# selection that call the mutated function (mutmut maps them in its first, stats, run). A run cut
# short goes on where it stopped when started again with the same modules (verdicts are kept in
# mutants/; a different set of modules starts afresh). LOG=file keeps mutmut's own output.
# TESTS="tests/sim/test_plant.py ..." runs the mutants against those test files only (their fast
# tests) instead of the selection of [tool.mutmut]: a lower bound of the score, much quicker for
# a module that slow set-ups (e.g. the stability check) call from many test files.
# Runs `mutmut run` in a copy of the tree (mutmut's mutants/ folder), then prints the score per
# module: killed / checked, where checked counts every mutant that was run or had no test to run
# (a mutant no test covers counts as surviving; skipped and unchecked ones are left out), and
# the mutants not killed, to inspect with `mutmut show NAME`. Needs the test extra
# (`pip install -e '.[test]'`).
set -euo pipefail
cd "$(dirname "$0")/.."
py=${PYTHON:-.venv/bin/python}
export OPENBLAS_NUM_THREADS=${OPENBLAS_NUM_THREADS:-1}  # small matrices: threads only cost time
for m in "$@"; do
  [ -f "src/notc_pin/$m.py" ] || { echo "no module src/notc_pin/$m.py" >&2; exit 2; }
done
# mutmut keeps its test map and verdicts in mutants/; made for another set of modules or tests
# they would leave the new modules' mutants without tests, so a different set starts afresh
modules="${*:-all}"
tests=${TESTS:-}
marker="$modules${tests:+ | $tests}"
if [ -d mutants ] && [ "$(cat mutants/.modules 2>/dev/null || echo all)" != "$marker" ]; then rm -rf mutants; fi
if [ $# -gt 0 ] || [ -n "$tests" ]; then
  saved=$(mktemp)
  cp pyproject.toml "$saved"
  trap 'cp "$saved" pyproject.toml; rm -f "$saved"' EXIT
  trap 'exit 130' INT TERM
  TESTS="$tests" "$py" - "$@" <<'EOF'
import os, re, sys
path = "pyproject.toml"
text = open(path, encoding="utf-8").read()


def narrow(text, key, items):
    lines = "".join(f'\n    "{x}",' for x in items)
    new, n = re.subn(rf"(?ms)^{key} = \[.*?^\]", f"{key} = [{lines}\n]", text, count=1)
    if n != 1:
        sys.exit(f"pyproject.toml: no {key} list in [tool.mutmut]")
    return new


if sys.argv[1:]:
    text = narrow(text, "only_mutate", [f"src/notc_pin/{m}.py" for m in sys.argv[1:]])
if os.environ["TESTS"]:
    text = narrow(
        text, "pytest_add_cli_args_test_selection", [*os.environ["TESTS"].split(), "-m", "not slow"]
    )
open(path, "w", encoding="utf-8").write(text)
EOF
fi
mkdir -p mutants && echo "$marker" >mutants/.modules
"$py" -m mutmut run --max-children "${JOBS:-2}" >"${LOG:-/dev/null}" 2>&1 || true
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
