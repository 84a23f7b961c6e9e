"""MkDocs hook: the docstrings' Sphinx roles (``:class:`~notc_pin.sim.Result```) become links to
the API pages where the name is documented, plain code where it is not."""

from __future__ import annotations

import html
import re

_ROLE = re.compile(r":(?:class|func|meth|mod|data|attr|exc|obj):\s*<code>(~?)([\w.]+)</code>")


def _link(match: re.Match) -> str:
    short, name = match.group(1), match.group(2)
    title = name.rsplit(".", 1)[-1] if short else name
    return (
        f'<autoref identifier="{html.escape(name)}" optional><code>{html.escape(title)}</code>'
        "</autoref>"
    )


def on_page_content(content: str, **kwargs) -> str:
    return _ROLE.sub(_link, content)
