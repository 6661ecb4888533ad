"""Reading the report page in tests: its tables, pictures, links and rates data, and checking a
cell against the JSON value its ``data-path`` points at."""

from __future__ import annotations

import json
from html.parser import HTMLParser

import pytest


class Page(HTMLParser):
    """Tables (by id: rows of cells with attributes and text), images, links (``href`` and
    ``src`` of every tag), scripts, and the folded rates tables' JSON by table id."""

    def __init__(self):
        super().__init__()
        self.tables, self.images, self.refs, self.scripts = {}, [], [], []
        self.rates_data = {}
        self._table = self._row = self._cell = None
        self._last_table = None
        self._script = None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        for key in ("href", "src"):
            if key in a:
                self.refs.append(a[key])
        if tag == "table":
            self._last_table = a.get("id", f"t{len(self.tables)}")
            self._table = self.tables.setdefault(self._last_table, [])
        elif tag == "tr" and self._table is not None:
            self._row = []
        elif tag == "td" and self._row is not None:
            self._cell = {"attrs": a, "text": ""}
        elif tag == "img":
            self.images.append(a)
        elif tag == "script":
            self.scripts.append(a)
            self._script = {"attrs": a, "text": ""}
        elif tag == "link":
            self.refs.append(a.get("href", ""))

    def handle_endtag(self, tag):
        if tag == "td" and self._cell is not None:
            self._cell["text"] = self._cell["text"].strip()
            self._row.append(self._cell)
            self._cell = None
        elif tag == "tr" and self._row is not None:
            if self._row:
                self._table.append(self._row)
            self._row = None
        elif tag == "table":
            self._table = None
        elif tag == "script" and self._script is not None:
            if self._script["attrs"].get("class") == "rates-data":
                self.rates_data[self._last_table] = json.loads(self._script["text"])
            self._script = None

    def handle_data(self, data):
        if self._cell is not None:
            self._cell["text"] += data
        if self._script is not None:
            self._script["text"] += data


def parse(page) -> Page:
    p = Page()
    p.feed(page)
    return p


def resolve(doc, pointer):
    """The value at a JSON pointer (RFC 6901)."""
    node = doc
    for part in pointer.lstrip("/").split("/"):
        part = part.replace("~1", "/").replace("~0", "~")
        node = node[int(part)] if isinstance(node, list) else node[part]
    return node


def check_cell(cell, value):
    """The cell's text shows ``value``: text equal, numbers within half a unit of the last
    digit shown (percentages with ``data-scale``), '–' for null."""
    text = cell["text"]
    if value is None:
        assert text == "\u2013", cell
        return
    if isinstance(value, str):
        assert text == value, cell
        return
    scale = float(cell["attrs"].get("data-scale", 1))
    num = text.replace(",", "").replace("%", "").strip()
    shown = float(num)
    want = value * scale
    if "e" in num:
        assert shown == pytest.approx(want, rel=5e-4), cell
    else:
        decimals = len(num.split(".")[1]) if "." in num else 0
        assert abs(shown - want) <= 0.5 * 10.0 ** -decimals * (1 + 1e-9) + 1e-12, (cell, value)


def rates_cells(data):
    """The cells the page's script makes from one rates table's JSON: (pointer, value, kind)
    per cell, in row order (the same rule as buildRates in meshtool/report/html.py)."""
    out = []
    for j, lv in enumerate(data["levels"]):
        for k, r in enumerate(lv["rates"]):
            row = [(f"{data['base']}/{j}/name", lv["name"], "text")]
            row += [(f"{data['base']}/{j}/rates/{k}/{f}", v, kind)
                    for (f, kind), v in zip(data["fields"], r)]
            out.append(row)
    return out
