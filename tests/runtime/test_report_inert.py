"""Data embedded in the report is inert: a name that holds '</script>', '<!--' or '&' cannot end the
JSON block, open a comment that swallows the rest of the page, or change the data (the page parsed
by the HTML standard's rules, html5lib)."""

from __future__ import annotations

import json

import pytest

from solardeploy.runtime.report.deployment_view import inert_json, view_html

HOSTILE = ("a<!--<script>", "x</script><p id=\"injected\">", "q&amp;\u2028\u2029", "--><!--")


def test_hostile_names_in_the_embedded_scene_stay_data():
    html5lib = pytest.importorskip("html5lib", reason="html5lib is not installed (the test extra)")
    data = {"scenarios": {name: {"title": f"title {name}", "t": [0.0]} for name in HOSTILE},
            "note": "</script><!--"}
    page = (f"<!DOCTYPE html><html><head><title>t</title></head><body>{view_html(data)}"
            '<p id="after">after</p></body></html>')
    tree = html5lib.parse(page, namespaceHTMLElements=False)
    blocks = [s for s in tree.iter("script") if s.get("id") == "deployment-data"]
    assert len(blocks) == 1
    assert json.loads(blocks[0].text) == data  # the same value, every name intact
    ids = [p.get("id") for p in tree.iter("p") if p.get("id")]
    assert ids == ["after"]  # nothing injected, nothing swallowed
    options = [o.text for o in tree.iter("option") if (o.text or "").startswith("title ")]
    assert options == [f"title {name}" for name in HOSTILE]  # the titles as text, not markup


def test_inert_json_escapes_what_html_would_read():
    text = inert_json({"k<>&": "\u2028\u2029</script>"})
    assert not set("<>&\u2028\u2029") & set(text)
    assert json.loads(text) == {"k<>&": "\u2028\u2029</script>"}
