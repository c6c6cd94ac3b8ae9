"""The HTML book's search, offline: an index of every page's words shipped beside the pages, and a
search page whose script looks a query up in it without a server or a network.

The index is a script (``search_index.js``, ``FFKSM_SEARCH = [...]``), not a JSON file, because a
browser that opens the book from disk (``file://``) refuses to ``fetch`` a file but runs a script
it is given. Each entry is a page's address, title and plain text; the search page ranks pages by
how many of the query's words they hold (title words counting more) and shows a snippet around the
first hit.

No chapter explains it; the HTML book uses it.
"""

from __future__ import annotations

import html
import json
import re

__all__ = ["plain_text", "index_script", "SEARCH_PAGE"]

_TAGS = re.compile(r"<(script|style|nav)\b.*?</\1>|<div class=\"ffksm-pager\">.*?</div>|<[^>]+>", re.S | re.I)


def plain_text(page_html: str) -> str:
    """A page's own words: its HTML without tags, scripts, styles, the sidebar and the previous and
    next links (every page has those), entities decoded, spaces collapsed."""
    return " ".join(html.unescape(_TAGS.sub(" ", page_html)).split())


def index_script(entries: list[dict]) -> str:
    """The index as a script: ``entries`` are ``{"href", "title", "text"}``."""
    return "window.FFKSM_SEARCH = " + json.dumps(entries, ensure_ascii=False) + ";\n"


SEARCH_PAGE = """<h1>Search</h1>
<form onsubmit="return false"><input id="q" type="search" placeholder="words to look for" autofocus
  style="font-size: 1.1em; width: 60%"></form>
<ol id="hits"></ol>
<script src="search_index.js"></script>
<script>
(function () {
  var box = document.getElementById("q"), list = document.getElementById("hits");
  function esc(s) { return s.replace(/[&<>"]/g, function (c) { return {"&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;"}[c]; }); }
  function run() {
    var words = box.value.toLowerCase().split(/\\s+/).filter(Boolean), hits = [];
    window.FFKSM_SEARCH.forEach(function (p) {
      var text = p.text.toLowerCase(), title = p.title.toLowerCase(), score = 0, first = -1;
      words.forEach(function (w) {
        var i = text.indexOf(w), n = text.split(w).length - 1;
        if (i >= 0) { score += Math.min(n, 5); if (first < 0 || i < first) first = i; }
        if (title.indexOf(w) >= 0) score += 5;
      });
      if (words.length && score) hits.push({p: p, score: score, at: Math.max(0, first - 60)});
    });
    hits.sort(function (a, b) { return b.score - a.score; });
    list.innerHTML = hits.map(function (h) {
      return '<li><a href="' + h.p.href + '">' + esc(h.p.title) + "</a><br><small>..." + esc(h.p.text.substr(h.at, 200)) + "...</small></li>";
    }).join("") || (words.length ? "<li>no page holds those words</li>" : "");
  }
  var q = new URLSearchParams(window.location.search).get("q");
  if (q) box.value = q;
  box.addEventListener("input", run);
  run();
})();
</script>
"""
