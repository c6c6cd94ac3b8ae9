"""The HTML book's equations: TeX in Markdown to MathML, and what is not an equation left alone."""

import html
import re

import pytest

from ffksm_lite.book.texmath import TexError, has_tex, markdown_tex_to_mathml


def test_inline_and_displayed_equations_become_mathml_with_their_tex_kept():
    out = markdown_tex_to_mathml(r"density $\sigma = 1 - e^{-\mathrm{ReLU}(B)}$, and" + "\n\n$$X' = R(A_1)^\\top (X - J)$$\n")
    assert out.count("<math") == 2 and 'display="inline"' in out and 'display="block"' in out
    assert "$" not in out and not has_tex(out)
    annotation = re.search(r'<annotation encoding="application/x-tex">(.*?)</annotation>', out).group(1)
    assert html.unescape(annotation) == "\\sigma = 1 - e^{-\\mathrm{ReLU}(B)}"
    assert "_" not in annotation and "\\" not in annotation  # entities: Markdown reads no emphasis or escape in them
    assert "<msup><mi>e</mi>" in out and "&#x003C3;" in out  # e to a power; sigma


def test_code_amounts_and_escaped_dollars_are_not_equations():
    text = "Run `echo $HOME` or\n\n```bash\nx=$1; echo $x$\n```\n\ncosts $5 to $6, a literal \\$ sign, $ spaced $."
    assert markdown_tex_to_mathml(text) == text
    assert not has_tex(text)
    assert has_tex("an equation $x^2$ here") and has_tex("$$a$$") and has_tex(r"old style \(x\)")


def test_an_equation_that_cannot_be_read_is_named_with_where_it_is():
    with pytest.raises(TexError, match=r"03_self_model cell 4: cannot render the equation 'x\^' \(Missing"):
        markdown_tex_to_mathml(r"a broken $x^$ one", where="03_self_model cell 4")
    with pytest.raises(TexError, match=r"unknown TeX command \\sigmaa"):
        markdown_tex_to_mathml(r"a typo $\sigmaa_k$", where="03_self_model cell 4")


def test_an_equation_may_start_with_a_digit_and_an_amount_does_not_pair_with_a_later_equation():
    out = markdown_tex_to_mathml(r"t from 0 to $4\pi$, costs $5 and $x$ later")
    assert out.count("<math") == 2 and "costs $5 and <math" in out


def test_an_equation_full_of_subscripts_survives_the_markdown_renderer_whole():
    import mistune

    text = "$$\\theta_t = \\mathrm{clip}_{[-\\pi/2,\\, \\pi/2]}\n(\\theta_{t-1} - \\eta\\, m_t / v_t)$$"
    out = mistune.create_markdown(escape=False)(markdown_tex_to_mathml(text))
    assert "<em>" not in out and out.count("<math") == 1
    assert html.unescape(re.search(r"<annotation[^>]*>(.*?)</annotation>", out).group(1)) == " ".join(text.strip("$").split())
