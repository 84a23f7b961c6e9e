"""Write one API reference page per public module of ``notc_pin`` (docs/api/) and the API part
of the nav in mkdocs.yml. Run after adding or removing a module: ``python docs/api_pages.py``."""

from __future__ import annotations

import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src"
API = ROOT / "docs" / "api"
MKDOCS = ROOT / "mkdocs.yml"
BEGIN, END = "  # api-pages: begin (docs/api_pages.py)", "  # api-pages: end"


def public_modules() -> list[str]:
    """Dotted names of the package's modules and subpackages, none with a leading underscore."""
    out = []
    for f in sorted((SRC / "notc_pin").rglob("*.py")):
        parts = list(f.relative_to(SRC).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        if not any(p.startswith("_") for p in parts):
            out.append(".".join(parts))
    return sorted(out)


def is_package(module: str) -> bool:
    return (SRC / Path(*module.split(".")) / "__init__.py").is_file()


def top_level_exports() -> dict[str, tuple[str, str | None]]:
    """The names ``notc_pin`` exports lazily: name -> (module, attribute or None)."""
    import ast

    tree = ast.parse((SRC / "notc_pin" / "__init__.py").read_text(encoding="utf-8"))
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(
            isinstance(t, ast.Name) and t.id == "_EXPORTS" for t in node.targets
        ):
            return ast.literal_eval(node.value)
    raise SystemExit("src/notc_pin/__init__.py: no _EXPORTS table")


def page(module: str) -> str:
    """A page: the module's docstring and members (a package: its docstring only; its names
    are documented on the pages of the modules that define them)."""
    options = "\n    options:\n      members: false" if is_package(module) else ""
    text = f"# `{module}`\n\n::: {module}{options}\n"
    if module == "notc_pin":
        rows = [
            f"| `notc_pin.{name}` | [`{mod}.{attr}`][{mod}.{attr}] |"
            if attr
            else f"| `notc_pin.{name}` | [`{mod}`]({mod}.md) (the module) |"
            for name, (mod, attr) in sorted(top_level_exports().items())
        ]
        text += "\n## Exported names\n\n| name | defined in |\n|---|---|\n" + "\n".join(rows) + "\n"
    return text


def nav_block(modules: list[str]) -> str:
    lines = [BEGIN, "  - API reference:", "    - api/index.md"]
    lines += [f"    - {m}: api/{m}.md" for m in modules]
    return "\n".join(lines + [END])


def index(modules: list[str]) -> str:
    rows = "\n".join(f"- [`{m}`]({m}.md)" for m in modules)
    return (
        "# API reference\n\n"
        "Generated from the docstrings, one page per module. The package's top level exports the "
        "entry points (`notc_pin.run`, `notc_pin.Scenario`, `notc_pin.Result`, ...); see "
        "[`notc_pin`](notc_pin.md).\n\n" + rows + "\n"
    )


def expected() -> dict[Path, str]:
    """Every generated file and its text (mkdocs.yml with the nav block replaced)."""
    modules = public_modules()
    files = {API / f"{m}.md": page(m) for m in modules}
    files[API / "index.md"] = index(modules)
    text = MKDOCS.read_text(encoding="utf-8")
    pattern = re.compile(re.escape(BEGIN) + ".*?" + re.escape(END), re.S)
    if not pattern.search(text):
        raise SystemExit(f"{MKDOCS}: no api-pages block")
    files[MKDOCS] = pattern.sub(lambda _: nav_block(modules), text)
    return files


def main() -> int:
    files = expected()
    for old in API.glob("*.md"):
        if old not in files:
            old.unlink()
    for path, text in files.items():
        if not path.is_file() or path.read_text(encoding="utf-8") != text:
            path.write_text(text, encoding="utf-8")
            print(f"wrote {path.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
