"""Text from data files, made safe to show in HTML and markdown: the one escaping helper.

Labels, clip names, captions, truth sentences and error messages come from
files a user may have downloaded. viser renders markdown *with* raw HTML, so a
label ``a`<iframe srcdoc=...>`b`` put between backticks closes the code span
and runs script in the panel. Every piece of such text that reaches HTML or
markdown goes through one of these functions:

* ``text(s)`` — prose. Every character that means something to HTML or to
  markdown becomes a numeric character reference (``<`` → ``&#60;``). Both
  read a reference as the literal character and never as markup, so the
  result is safe as HTML text, inside an HTML attribute, in a markdown
  paragraph and in a markdown table cell. Line breaks become spaces (a blank
  line would end an HTML block inside markdown).
* ``code(s)`` — a markdown code span: a fence longer than any run of
  backticks in ``s``, so nothing inside can close it; the renderer escapes
  its content (viser's too: a code span binds before raw HTML). Never inside
  a table cell, where a ``|`` would split the cell first.
* ``html_code(s)`` — ``<code>`` around ``text(s)``: code for HTML and for
  markdown that passes HTML through (viser).
"""

from __future__ import annotations

import re

#: characters kept as they are: letters, digits, space and punctuation that can
#: neither open a tag, an attribute, an entity, a code span, a link nor a table
#: cell (``_`` can at most emphasise, kept so that ``LH_P1`` stays readable; ``:``
#: and ``@`` go, or GitHub-flavoured markdown turns ``https://x`` and ``a@b`` into links)
_SAFE = frozenset("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789 ,.;?=/%+$^_-()!")
_WWW = re.compile(r"(?i)\b(www)\.")
_BREAKS = re.compile(r"[\x00-\x1f\x7f\u2028\u2029]+")
#: format characters (bidi overrides such as U+202E) make a name display as another: shown as U+FFFD
_FORMAT = re.compile(r"[\u00ad\u061c\u180e\u200b-\u200f\u202a-\u202e\u2060-\u2064\u2066-\u206f\ufeff]")


def _one_line(s: object) -> str:
    return _FORMAT.sub("\ufffd", _BREAKS.sub(" ", str(s)))


def text(s: object, keep_lines: bool = False) -> str:
    """``s`` as literal text in HTML or markdown (see the module's docstring);
    ``keep_lines``: line breaks as references too, for ``<pre>``."""
    if keep_lines:
        s = "\n".join(_one_line(line) for line in str(s).split("\n"))
    line = str(s) if keep_lines else _one_line(s)
    out = "".join(c if c in _SAFE or (ord(c) > 127 and c.isprintable()) else f"&#{ord(c)};" for c in line)
    return _WWW.sub(r"\1&#46;", out)   # GitHub-flavoured markdown links a bare www.x too


def code(s: object) -> str:
    """``s`` as a markdown code span that nothing in ``s`` can close."""
    line = _one_line(s)
    longest = max((len(run) for run in re.findall(r"`+", line)), default=0)
    fence = "`" * (longest + 1)
    pad = " " if line.startswith(("`", " ")) or line.endswith(("`", " ")) else ""  # CommonMark strips one each side
    return f"{fence}{pad}{line}{pad}{fence}"


def html_code(s: object) -> str:
    """``s`` as inline code in HTML, or in markdown that renders HTML."""
    return f"<code>{text(s)}</code>"


__all__ = ["code", "html_code", "text"]
