"""pipeline.markup: the one escaping helper for text from data files (labels, names, captions)."""

import re

from hypothesis import given, strategies as st

from pipeline import markup

HOSTILE = ["a`<iframe srcdoc=\"<script>x</script>\"></iframe>`b", "<img src=x onerror=alert(1)>",
           "[click](javascript:alert(1))", "![x](http://evil.example/t.png)", "a | b", "line\n\nbreak",
           "https://evil.example", "www.evil.example", "x@y.z", "abc\u202eexe.txt", "&lt;", "**bold**", "# title"]


@given(st.one_of(st.sampled_from(HOSTILE), st.text()))
def test_text_leaves_nothing_that_html_or_markdown_reads_as_markup(s):
    out = markup.text(s)
    bare = re.sub(r"&#\d+;", "", out)                     # only numeric references, never a bare &
    assert not set(bare) & set("<>\"'`[]|\\*~#:@&\n\r\x00")
    assert "\u202e" not in out and "www." not in out.lower()


@given(st.one_of(st.sampled_from(HOSTILE), st.text()))
def test_a_code_span_cannot_be_closed_from_inside(s):
    out = markup.code(s)
    fence = re.match(r"`+", out).group(0)
    inner = out[len(fence):-len(fence)]
    assert out.endswith(fence) and all(len(run) < len(fence) for run in re.findall(r"`+", inner))
    assert "\n" not in out


def test_readable_text_stays_readable():
    assert markup.text("LH_P1 bowl Pour pot (frames 7-94), 0.02") == "LH_P1 bowl Pour pot (frames 7-94), 0.02"
    assert markup.code("RH_P1 spoon Stir pot") == "`RH_P1 spoon Stir pot`"
    assert markup.text("a\nb", keep_lines=True) == "a&#10;b"
