"""MkDocs hook: the numpydoc docstrings use a few reStructuredText constructs (``:class:`X```,
``:math:`x```, ``.. math::``) that Markdown leaves as literal text; show them as code instead.

The docstrings stay as they are (Sphinx-style roles read well in ``help()`` and in an IDE);
this only tidies the rendered API reference.
"""

from __future__ import annotations

import re

# :class:`~dipolarnav.X` renders as ":class:<code>~dipolarnav.X</code>"; "~" keeps the last name.
_ROLE = re.compile(r":(?:class|func|meth|mod|data|attr|exc|obj|math):<code>(~?)([^<]*)</code>")
# ".. math::" alone before a code block, or at the start of a paragraph holding the formula.
_MATH_ALONE = re.compile(r"<p>\.\. math::</p>\s*")
_MATH_PARAGRAPH = re.compile(r"<p>\.\. math::\n(.*?)</p>", re.S)


def _role(match: re.Match) -> str:
    tilde, target = match.groups()
    return f"<code>{target.rsplit('.', 1)[-1] if tilde else target}</code>"


def on_page_content(html: str, **kwargs) -> str:
    html = _MATH_ALONE.sub("", html)
    html = _MATH_PARAGRAPH.sub(lambda m: f"<pre><code>{m.group(1).strip()}</code></pre>", html)
    return _ROLE.sub(_role, html)
