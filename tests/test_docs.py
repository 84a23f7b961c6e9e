"""The documentation site: an API page for every public module, pages written by the generator up
to date, Python examples free of private calls, and ``mkdocs build --strict`` offline."""

import ast
import importlib.util
import os
import pkgutil
import re
import subprocess
import sys
from pathlib import Path

import pytest

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
SRC = ROOT / "src"


def _generator():
    spec = importlib.util.spec_from_file_location("api_pages", DOCS / "api_pages.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _modules_by_pkgutil() -> list[str]:
    """Every module of the package, found by pkgutil over the source folders (without importing
    them; not by the generator's file walk)."""

    def walk(folder: Path, prefix: str) -> list[str]:
        out = [prefix]
        for info in pkgutil.iter_modules([str(folder)]):
            if info.name.startswith("_"):
                continue
            name = f"{prefix}.{info.name}"
            out += walk(folder / info.name, name) if info.ispkg else [name]
        return out

    return sorted(walk(SRC / "notc_pin", "notc_pin"))


def test_the_module_list_has_the_package_layers():
    modules = _modules_by_pkgutil()
    for name in ("notc_pin.sim.loop", "notc_pin.control", "notc_pin.apps.cli", "notc_pin.errors"):
        assert name in modules
    assert len(modules) > 40


def test_every_public_module_has_an_api_page_in_the_nav():
    nav = (ROOT / "mkdocs.yml").read_text(encoding="utf-8")
    missing = []
    for m in _modules_by_pkgutil():
        page = DOCS / "api" / f"{m}.md"
        if not page.is_file() or f"::: {m}\n" not in page.read_text(encoding="utf-8"):
            missing.append(f"{m}: no page")
        elif f"- {m}: api/{m}.md\n" not in nav:
            missing.append(f"{m}: not in the nav")
    assert missing == []


def test_generated_pages_and_nav_are_up_to_date():
    stale = [
        str(path.relative_to(ROOT))
        for path, text in _generator().expected().items()
        if not path.is_file() or path.read_text(encoding="utf-8") != text
    ]
    assert stale == [], "run: python docs/api_pages.py"
    pages = {p.name for p in (DOCS / "api").glob("*.md")}
    assert pages == {f"{m}.md" for m in _modules_by_pkgutil()} | {"index.md"}


def test_the_hook_links_sphinx_roles():
    spec = importlib.util.spec_from_file_location("hooks", DOCS / "hooks.py")
    hooks = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(hooks)
    out = hooks.on_page_content(
        "see :class:<code>~notc_pin.sim.Result</code> and :func: <code>f</code>"
    )
    assert out == (
        'see <autoref identifier="notc_pin.sim.Result" optional><code>Result</code></autoref>'
        ' and <autoref identifier="f" optional><code>f</code></autoref>'
    )


def test_every_docs_page_is_in_the_nav():
    nav = (ROOT / "mkdocs.yml").read_text(encoding="utf-8")
    listed = set(re.findall(r"^\s*- (?:[^:\n]+: )?(\S+\.md)\s*$", nav, re.M))
    pages = {str(p.relative_to(DOCS)) for p in DOCS.rglob("*.md")}
    assert pages - listed == set()
    assert listed - pages == set()


_PRIVATE_CALL = re.compile(r"\.(_[a-z][A-Za-z0-9_]*)\(")


def _python_blocks(path: Path) -> list[str]:
    return re.findall(r"```python\n(.*?)```", path.read_text(encoding="utf-8"), re.S)


def test_the_private_call_pattern_finds_one():
    assert _PRIVATE_CALL.findall("self._init_signals()\nsuper().__init__(nv=2)\n") == [
        "_init_signals"
    ]


def test_python_examples_compile_and_call_no_private_method():
    paths = [ROOT / "README.md", *sorted(DOCS.glob("*.md"))]
    blocks = [(p, b) for p in paths for b in _python_blocks(p)]
    assert len(blocks) >= 4  # the quick start (2), extending (2)
    bad = []
    for path, block in blocks:
        compile(block, str(path), "exec")
        bad += [f"{path.name}: {name}" for name in _PRIVATE_CALL.findall(block)]
    assert bad == []


def test_the_test_extra_brings_mkdocs_and_its_plugins():
    extra = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    names = {
        re.split(r"[<>=\[; ]", r, maxsplit=1)[0]
        for r in extra["project"]["optional-dependencies"]["test"]
    }
    assert {"mkdocs", "mkdocs-material", "mkdocstrings"} <= names
    test = " ".join(extra["project"]["optional-dependencies"]["test"])
    assert "mkdocstrings[python]" in test


def test_the_theme_fetches_no_web_fonts():
    text = (ROOT / "mkdocs.yml").read_text(encoding="utf-8")
    assert re.search(r"^theme:\n(?:  .*\n)*?  font: false", text, re.M)
    assert "privacy" not in text  # the privacy plugin downloads assets at build time


def _public_definitions(module: str) -> list[str]:
    """Public classes and functions a module (not a package) defines at its top level."""
    path = SRC / Path(*module.split("."))
    if (path / "__init__.py").is_file():
        return []
    tree = ast.parse(path.with_suffix(".py").read_text(encoding="utf-8"))
    return [
        n.name
        for n in tree.body
        if isinstance(n, ast.FunctionDef | ast.ClassDef) and not n.name.startswith("_")
    ]


@pytest.mark.slow
def test_mkdocs_build_strict_offline(tmp_path):
    """The site builds in strict mode with the network unreachable (any download would fail
    through the dead proxy), and every module's page is rendered from its docstrings."""
    site = tmp_path / "site"
    env = dict(os.environ, PYTHONPATH=str(SRC), NO_MKDOCS_2_WARNING="1")
    for var in ("HTTP_PROXY", "HTTPS_PROXY", "http_proxy", "https_proxy", "ALL_PROXY"):
        env[var] = "http://127.0.0.1:9"
    env.pop("NO_PROXY", None)
    env.pop("no_proxy", None)
    proc = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "-f", "mkdocs.yml", "-d", str(site)],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    unrendered = []
    for m in _modules_by_pkgutil():
        html = (site / "api" / m / "index.html").read_text(encoding="utf-8")
        defined = _public_definitions(m)
        if "doc-module" not in html or (
            defined and not any(f'id="{m}.{d}"' in html for d in defined)
        ):
            unrendered.append(m)
    assert unrendered == []
    home = (site / "index.html").read_text(encoding="utf-8")
    assert "register_controller" in home  # the README's quick start, included
    for page in (p for p in site.rglob("*.html") if p.is_file()):  # a module is named html
        text = page.read_text(encoding="utf-8")
        assert "fonts.googleapis.com" not in text and "fonts.gstatic.com" not in text, page
        assert re.search(r":(class|func|meth|mod):\s*<code>", text) is None, page  # docs/hooks.py
