"""A scan of every test file for checks that cannot fail.

Flagged (by the syntax tree, so formatting does not hide them):

* ``assert <truthy constant>`` (``assert True``, ``assert 1``, ``assert "text"``) and
  ``assert (cond, "message")`` (a non-empty tuple is always true);
* an ``or`` with a truthy constant operand in an assert (``assert check or True``);
* a comparison inside an assert whose two sides are the same expression (``x == x``,
  ``x <= x``, ``x is x``), also ``x == pytest.approx(x)`` and a JSON round trip of the other side
  (``x == json.loads(json.dumps(x))``, true for anything read back from JSON);
* a comparison call (``assert_allclose``, ``np.allclose``, ``assert_array_equal``, ...) whose two
  compared arguments are the same expression.

"Same expression" is the same syntax tree with no calls in it other than to pure numpy / math
functions, so ``run(s) == run(s)`` (a determinism check) is not flagged.

The scanner is tested on inline sources first, so that the scan of the tests cannot pass by
finding nothing.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parent

COMPARISON_CALLS = {
    "assert_allclose",
    "assert_array_equal",
    "assert_array_almost_equal",
    "assert_almost_equal",
    "assert_approx_equal",
    "assert_equal",
    "assert_array_max_ulp",
    "assert_frame_equal",
    "assert_series_equal",
    "allclose",
    "isclose",
    "array_equal",
    "array_equiv",
    "assertEqual",
    "assertAlmostEqual",
}
PASSING_OPS = (ast.Eq, ast.Is, ast.LtE, ast.GtE)  # true when both sides are the same value
PURE_MODULES = {"np", "numpy", "math"}
ROUND_TRIPS = {("loads", "dumps")}


def _callee(func: ast.expr) -> str | None:
    if isinstance(func, ast.Attribute):
        return func.attr
    if isinstance(func, ast.Name):
        return func.id
    return None


def _pure(node: ast.expr) -> bool:
    """No calls in ``node`` except to functions of numpy / math (not numpy.random)."""
    for sub in ast.walk(node):
        if isinstance(sub, ast.Call):
            f = sub.func
            root = f
            chain = []
            while isinstance(root, ast.Attribute):
                chain.append(root.attr)
                root = root.value
            if not (isinstance(root, ast.Name) and root.id in PURE_MODULES and chain):
                return False
            if "random" in chain:
                return False
    return True


def _same(a: ast.expr, b: ast.expr) -> bool:
    return ast.dump(a) == ast.dump(b) and _pure(a)


def _truthy_constant(node: ast.expr) -> bool:
    if isinstance(node, ast.Constant):
        return bool(node.value)
    return isinstance(node, ast.Tuple) and len(node.elts) > 0


def _wraps(outer: ast.expr, inner: ast.expr) -> str | None:
    """'approx' or 'round trip' if ``outer`` is approx(inner) or loads(dumps(inner))."""
    if not isinstance(outer, ast.Call) or not outer.args:
        return None
    name = _callee(outer.func)
    arg = outer.args[0]
    if name == "approx" and _same(arg, inner):
        return "approx"
    for load, dump in ROUND_TRIPS:
        if (
            name == load
            and isinstance(arg, ast.Call)
            and _callee(arg.func) == dump
            and arg.args
            and _same(arg.args[0], inner)
        ):
            return "round trip"
    return None


def find_tautologies(source: str, filename: str = "<string>") -> list[tuple[int, str]]:
    """(line, reason) for every check in ``source`` that cannot fail."""
    tree = ast.parse(source, filename)
    found: list[tuple[int, str]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Assert):
            test = node.test
            if _truthy_constant(test):
                found.append((node.lineno, "assert of a constant that is always true"))
            for sub in ast.walk(test):
                if isinstance(sub, ast.BoolOp) and isinstance(sub.op, ast.Or):
                    if any(_truthy_constant(v) for v in sub.values):
                        found.append((sub.lineno, "'or' with an always-true operand"))
                if isinstance(sub, ast.Compare):
                    sides = [sub.left, *sub.comparators]
                    for op, a, b in zip(sub.ops, sides, sides[1:], strict=False):
                        if isinstance(op, PASSING_OPS) and _same(a, b):
                            found.append((sub.lineno, "comparison of an expression with itself"))
                        elif isinstance(op, ast.Eq):
                            how = _wraps(b, a) or _wraps(a, b)
                            if how:
                                found.append((sub.lineno, f"comparison with its own {how}"))
        if isinstance(node, ast.Call) and _callee(node.func) in COMPARISON_CALLS:
            args = list(node.args[:2])
            kw = {k.arg: k.value for k in node.keywords}
            for name in ("actual", "desired", "a", "b", "x", "y", "first", "second"):
                if name in kw and len(args) < 2:
                    args.append(kw[name])
            if len(args) == 2 and _same(args[0], args[1]):
                found.append((node.lineno, f"{_callee(node.func)}() of an expression with itself"))
    return sorted(set(found))


# --- the scanner on inline sources ----------------------------------------------------------

BAD = """
import json
import numpy as np
import pytest
def test_bad(a, b, result):
    assert True                                                  # line 6
    assert (a == b, "message")                                   # line 7
    assert [p for p in a] == sorted(a) or True                   # line 8
    assert a == a                                                # line 9
    assert np.all(result["x"] - result["y"] <= result["x"] - result["y"])  # line 10
    np.testing.assert_allclose(result["q"] - a, result["q"] - a)  # line 11
    assert np.allclose(np.abs(a), np.abs(a))                      # line 12
    assert a.metrics == json.loads(json.dumps(a.metrics))         # line 13
    assert b == pytest.approx(b)                                  # line 14
    np.testing.assert_array_equal(actual=a, desired=a)            # line 15
    assert 1                                                      # line 16
    assert a is a                                                 # line 17
"""
BAD_LINES = list(range(6, 18))

CLEAN = """
import json
import numpy as np
import pytest
def test_clean(a, b, run, sc, rng):
    assert a == b
    assert a or b
    assert not a
    assert a != a + 1
    assert run(sc) == run(sc)                       # determinism: two runs, compared
    np.testing.assert_allclose(a["q"], b["q"])
    np.testing.assert_allclose(rng.normal(), rng.normal())
    assert np.random.rand() <= np.random.rand() or b
    assert a.metrics == json.loads(json.dumps(b.metrics))
    assert a == pytest.approx(b)
    assert False, "unreachable"
    x = True or a                                   # not an assert
    with pytest.raises(ValueError):
        assert 0
"""


def test_scanner_finds_every_planted_tautology():
    found = find_tautologies(BAD)
    assert sorted({line for line, _ in found}) == BAD_LINES, found
    reasons = " | ".join(r for _, r in found)
    for word in ("constant", "'or'", "itself", "round trip", "approx", "assert_allclose()"):
        assert word in reasons


def test_scanner_accepts_checks_that_can_fail():
    assert find_tautologies(CLEAN) == []


def test_no_test_file_has_a_check_that_cannot_fail():
    files = sorted(TESTS.rglob("*.py"))
    assert len(files) > 10  # the scan really looks at the test tree
    report = []
    for path in files:
        for line, reason in find_tautologies(path.read_text(), str(path)):
            report.append(f"{path.relative_to(TESTS.parent)}:{line}: {reason}")
    if report:
        pytest.fail("checks that cannot fail:\n" + "\n".join(report), pytrace=False)
