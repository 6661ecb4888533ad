"""The report page: one HTML file (inline CSS and JS, no network access) and its pictures.

Pictures are PNG files next to the page (``img/NAME.png``, relative links, so the folder can be
copied; :mod:`.folder`), each mesh's loaded by the page's script as it comes near the window
(:func:`img_tag`), or embedded as base64 data URIs where :func:`render_page` is given their
bytes instead of a :class:`Picture`.

Every table cell is written from the report document and names where its value lives in
``report.json``: ``<td data-path="/meshes/0/levels/2/faces" data-value="20480">20,480</td>``
(``data-path`` is a JSON pointer, RFC 6901; ``data-scale="100"`` marks percentages). The
largest table of each mesh, every criterion at every threshold, is written as the JSON of its
values (``<script type="application/json" class="rates-data">``) inside its folded
``<details>``, and the inline script builds its cells, with the same attributes, when it is
first opened: a library of 77 meshes has about 100,000 such cells, which made the page slow to
open. Each mesh's section is laid out only when it comes near the window
(``content-visibility: auto``; docs/report.md has the measurements).
"""

from __future__ import annotations

import base64
import html as _html
import json
import struct
from dataclasses import dataclass

__all__ = ["render_page", "img_tag", "Picture", "RATES_FIELDS"]

#: Columns of the folded rates table after the level name: the keys of a ``rates`` entry and
#: their display kind (:func:`cell`).
RATES_FIELDS = (("criterion", "text"), ("threshold", "float"), ("skip_count", "int"),
                ("skip_rate", "pct"), ("skip_area_rate", "pct"), ("false_skip_count", "int"),
                ("false_skip_rate", "pct"))


@dataclass(frozen=True)
class Picture:
    """A picture linked from the page: ``src`` relative to the page, size in pixels."""

    src: str
    width: int
    height: int

    @classmethod
    def of_png(cls, src: str, png: bytes) -> "Picture":
        """The picture at ``src`` whose PNG bytes are ``png`` (size from the IHDR chunk)."""
        w, h = struct.unpack(">II", png[16:24])
        return cls(src=src, width=int(w), height=int(h))


CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;margin:24px auto;max-width:1180px;
color:#222;line-height:1.4;padding:0 12px}
h1{font-size:1.5em;margin-bottom:0.2em} h2{margin-top:2em;border-bottom:1px solid #ccc}
h3{margin-top:1.4em;font-size:1.05em}
table{border-collapse:collapse;margin:0.6em 0;font-size:0.82em}
th,td{border:1px solid #ddd;padding:2px 6px;text-align:right;white-space:nowrap}
th{background:#f3f3f3;position:sticky;top:0;white-space:normal;vertical-align:bottom;min-width:3.5em} td.t,th.t{text-align:left}
table.sortable th{cursor:pointer} table.sortable th:hover{background:#e4e4f4}
tr:nth-child(even) td{background:#fafafa}
img{max-width:100%;border:1px solid #eee} figure{display:inline-block;margin:6px;vertical-align:top}
figcaption{font-size:0.8em;color:#555;max-width:420px} .note{color:#8a5a00} .fail{color:#b00}
.wrap{overflow-x:auto} details{margin:0.6em 0} code{background:#f4f4f4;padding:0 3px}
section.mesh{content-visibility:auto;contain-intrinsic-size:auto 2400px}
"""

JS = """
// Click a column header of a sortable table to sort by it (again: the other way). Values come
// from data-value (numbers numerically, text alphabetically); empty cells go last.
// index.html#sort=TABLE_ID:COLUMN:asc|desc sorts on opening (e.g. #sort=library:1:desc).
function sortable(table){
  table.querySelectorAll('th').forEach(function(th, col){
    th.addEventListener('click', function(){
      var body = table.tBodies[0], rows = Array.prototype.slice.call(body.rows);
      var asc = th.getAttribute('data-sort') !== 'asc';
      table.querySelectorAll('th').forEach(function(h){h.removeAttribute('data-sort');});
      th.setAttribute('data-sort', asc ? 'asc' : 'desc');
      function key(r){var c = r.cells[col], v = c.getAttribute('data-value');
        if (v === null) v = c.textContent;
        if (v === '') return null;
        var x = Number(v); return isNaN(x) ? v : x;}
      rows.sort(function(a, b){var x = key(a), y = key(b);
        if (x === null || y === null) return (x === null) - (y === null);
        var d = (typeof x === 'number' && typeof y === 'number') ? x - y
                : String(x).localeCompare(String(y));
        return asc ? d : -d;});
      rows.forEach(function(r){body.appendChild(r);});
    });
  });
}
document.querySelectorAll('table.sortable').forEach(sortable);
// The folded table of every criterion at every threshold: its values are the JSON in the
// <script class="rates-data"> beside it; its cells are made when it is first opened, formatted
// as the page's Python writer formats them (meshtool/report/html.py: cell).
function fmtG4(v){  // Python's format(v, '.4g')
  if (v === 0) return '0';
  var e = v.toExponential(3), i = e.indexOf('e'), x = Number(e.slice(i + 1));
  var strip = function(s){ return s.indexOf('.') < 0 ? s : s.replace(/0+$/, '').replace(/\\.$/, ''); };
  if (x < -4 || x >= 4) return strip(e.slice(0, i)) + 'e' + (x < 0 ? '-' : '+') + (Math.abs(x) < 10 ? '0' : '') + Math.abs(x);
  return strip(v.toFixed(3 - x));
}
function fmtCell(td, v, kind){
  if (v === null) { td.setAttribute('data-value', ''); td.textContent = '\\u2013'; return; }
  td.setAttribute('data-value', String(v));
  if (kind === 'text') { td.className = 't'; td.textContent = v; return; }
  if (kind === 'pct') { td.setAttribute('data-scale', '100'); td.textContent = (100 * v).toFixed(1) + ' %'; return; }
  if (kind === 'int') { td.textContent = String(Math.trunc(v)).replace(/\\B(?=(\\d{3})+(?!\\d))/g, ','); return; }
  td.textContent = fmtG4(v);
}
function buildRates(det){
  var data = JSON.parse(det.querySelector('script.rates-data').textContent);
  var body = det.querySelector('table').tBodies[0];
  data.levels.forEach(function(lv, j){
    lv.rates.forEach(function(r, k){
      var tr = document.createElement('tr'), td = document.createElement('td');
      td.setAttribute('data-path', data.base + '/' + j + '/name'); fmtCell(td, lv.name, 'text');
      tr.appendChild(td);
      data.fields.forEach(function(f, c){
        td = document.createElement('td');
        td.setAttribute('data-path', data.base + '/' + j + '/rates/' + k + '/' + f[0]);
        fmtCell(td, r[c], f[1]); tr.appendChild(td);
      });
      body.appendChild(tr);
    });
  });
  det.setAttribute('data-built', 'ok');
}
document.querySelectorAll('details.rates').forEach(function(det){
  det.addEventListener('toggle', function(){
    if (det.open && !det.hasAttribute('data-built')) buildRates(det);
  });
});
(function(){
  var m = /^#sort=([A-Za-z0-9_-]+):([0-9]+):(asc|desc)$/.exec(location.hash);
  var t = m && document.getElementById(m[1]);
  var th = t && t.tHead && t.tHead.rows[0].cells[Number(m[2])];
  if (th) { th.click(); if (m[3] === 'desc') th.click(); }
})();
// Pictures with data-src (each mesh's): loaded when they come near the window, or printed.
(function(){
  function show(img){ if (img.hasAttribute('data-src')) {
    img.src = img.getAttribute('data-src'); img.removeAttribute('data-src'); } }
  var later = Array.prototype.slice.call(document.querySelectorAll('img[data-src]'));
  window.addEventListener('beforeprint', function(){ later.forEach(show); });
  if (!('IntersectionObserver' in window)) { later.forEach(show); return; }
  var io = new IntersectionObserver(function(entries){
    entries.forEach(function(e){ if (e.isIntersecting) { show(e.target); io.unobserve(e.target); } });
  }, {rootMargin: '1500px 0px'});
  later.forEach(function(img){ io.observe(img); });
  // the mesh a #link opens at (or jumps to): its pictures now, not when the observer's
  // first rendering frame comes (a headless or busy browser may dump the page before it)
  function opened(){ var el = location.hash && document.getElementById(
      decodeURIComponent(location.hash.slice(1)));
    var sec = el && el.closest && el.closest('section');
    if (sec) Array.prototype.forEach.call(sec.querySelectorAll('img[data-src]'),
      function(img){ show(img); io.unobserve(img); }); }
  opened();
  window.addEventListener('hashchange', opened);
})();
window.addEventListener('load', function(){
  var ok = Array.prototype.filter.call(document.images, function(i){
    return i.complete && i.naturalWidth > 0;}).length;
  document.body.setAttribute('data-images-shown', ok + '/' + document.images.length);
});
document.body.setAttribute('data-js', 'ok');
"""

CRIT_SHORT = {"eta": "eta", "eta-quadratic": "eta-quad", "eta-linear": "eta-lin", "bound": "bound"}


def esc(s) -> str:
    return _html.escape(str(s), quote=True)


def img_tag(image, alt: str, *, lazy: bool = False) -> str:
    """An <img> of a :class:`Picture` (a relative link, with its size, inside a link to the
    picture's file) or of PNG bytes (embedded as a base64 data URI).

    ``lazy``: the link is in ``data-src`` and the page's script moves it to ``src`` when the
    picture comes within 1500 px of the window (or the page is printed), so that opening the
    page waits for the library's plots only, not for the hundreds of pictures of its meshes
    (``loading="lazy"`` did not defer them in headless Chromium 156). Without scripts such a
    picture is its link, named by its ``alt`` text.
    """
    if isinstance(image, Picture):
        src = esc(image.src)
        return (f'<a href="{src}"><img alt="{esc(alt)}" {"data-src" if lazy else "src"}="{src}"'
                f' width="{image.width}" height="{image.height}"></a>')
    b64 = base64.b64encode(image).decode("ascii")
    return f'<img alt="{esc(alt)}" src="data:image/png;base64,{b64}">'


def _ptr(*parts) -> str:
    return "/" + "/".join(str(p).replace("~", "~0").replace("/", "~1") for p in parts)


def cell(value, path, kind: str = "float") -> str:
    """A <td> for ``value`` at JSON pointer ``path``; ``kind`` picks the display format.

    kinds: ``int`` (thousands separators), ``pct`` (fraction shown as percent, 1 decimal),
    ``deg`` / ``sec`` (2 decimals), ``float`` (4 significant digits), ``text``.
    """
    attrs = f' data-path="{esc(path)}"'
    if value is None:
        return f'<td{attrs} data-value="">&ndash;</td>'
    if kind == "text":
        return f'<td class="t"{attrs} data-value="{esc(value)}">{esc(value)}</td>'
    if kind == "int":
        txt = f"{int(value):,}"
    elif kind == "pct":
        attrs += ' data-scale="100"'
        txt = f"{100 * value:.1f} %"
    elif kind in ("deg", "sec"):
        txt = f"{value:.2f}"
    else:
        txt = f"{value:.4g}"
    return f'<td{attrs} data-value="{esc(repr(value))}">{esc(txt)}</td>'


def _th(labels, title=None) -> str:
    out = []
    for lab in labels:
        cls = ' class="t"' if lab.startswith("~") else ""
        out.append(f"<th{cls}>{esc(lab.lstrip('~'))}</th>")
    return "<thead><tr>" + "".join(out) + "</tr></thead>"


def _rate_index(level, criterion, threshold):
    for i, r in enumerate(level["rates"]):
        if r["criterion"] == criterion and r["threshold"] == threshold:
            return i
    raise KeyError((criterion, threshold))


def _library_table(doc) -> str:
    p = doc["parameters"]
    t = p["reference_threshold"]
    crits = p["criteria"]
    head = (["~mesh", "faces", "vertices", "levels", "angle median (deg)", "eta median",
             "bound/eta median"] + [f"skip {CRIT_SHORT.get(c, c)} (%)" for c in crits]
            + [f"false skip {CRIT_SHORT.get(c, c)} (%)" for c in crits if c != "bound"]
            + ["densest level faces", "densest skip eta (%)" if "eta" in crits else
               f"densest skip {crits[0]} (%)", "seconds"])
    rows = []
    dense_c = "eta" if "eta" in crits else crits[0]
    for i, m in enumerate(doc["meshes"]):
        s = m["summary"]
        b = ("meshes", i, "summary")
        cells = [f'<td class="t" data-path="{esc(_ptr("meshes", i, "name"))}" '
                 f'data-value="{esc(m["name"])}"><a href="#{m["id"]}">{esc(m["name"])}</a></td>',
                 cell(s["faces"], _ptr(*b, "faces"), "int"),
                 cell(s["vertices"], _ptr(*b, "vertices"), "int"),
                 cell(s["levels"], _ptr(*b, "levels"), "int"),
                 cell(s["angle_median_deg"], _ptr(*b, "angle_median_deg"), "deg"),
                 cell(s["eta_median"], _ptr(*b, "eta_median")),
                 cell(s["bound_over_eta_median"], _ptr(*b, "bound_over_eta_median"))]
        cells += [cell(s["skip_rate"][c], _ptr(*b, "skip_rate", c), "pct") for c in crits]
        cells += [cell(s["false_skip_rate"][c], _ptr(*b, "false_skip_rate", c), "pct")
                  for c in crits if c != "bound"]
        cells += [cell(s["densest_faces"], _ptr(*b, "densest_faces"), "int"),
                  cell(s["densest_skip_rate"][dense_c], _ptr(*b, "densest_skip_rate", dense_c),
                       "pct"),
                  cell(s["seconds"], _ptr(*b, "seconds"), "sec")]
        rows.append("<tr>" + "".join(cells) + "</tr>")
    return (f'<p>Original level of each mesh at threshold {t:g} (click a column to sort).</p>'
            f'<div class="wrap"><table id="library" class="sortable">{_th(head)}<tbody>'
            + "".join(rows) + "</tbody></table></div>")


def _aggregate_table(doc) -> str:
    p = doc["parameters"]
    t = p["reference_threshold"]
    crits = p["criteria"]
    tk = repr(float(t))
    head = ["faces from", "faces to", "geometric mean faces", "levels", "faces total"] + \
        [f"skip {CRIT_SHORT.get(c, c)} (%)" for c in crits] + \
        [f"false skip {CRIT_SHORT.get(c, c)} (%)" for c in crits if c != "bound"]
    rows = []
    for i, b in enumerate(doc["library"]["aggregate"]):
        base = ("library", "aggregate", i)
        cells = [cell(b["faces_lo"], _ptr(*base, "faces_lo")),
                 cell(b["faces_hi"], _ptr(*base, "faces_hi")),
                 cell(b["faces_geomean"], _ptr(*base, "faces_geomean")),
                 cell(b["levels"], _ptr(*base, "levels"), "int"),
                 cell(b["faces_total"], _ptr(*base, "faces_total"), "int")]
        cells += [cell(b["rates"][c][tk]["skip_rate"], _ptr(*base, "rates", c, tk, "skip_rate"),
                       "pct") for c in crits]
        cells += [cell(b["rates"][c][tk]["false_skip_rate"],
                       _ptr(*base, "rates", c, tk, "false_skip_rate"), "pct")
                  for c in crits if c != "bound"]
        rows.append("<tr>" + "".join(cells) + "</tr>")
    return (f'<p>Every level of every mesh pooled by face count (half decades), threshold '
            f'{t:g}: skipping faces over all faces of the bin.</p>'
            f'<div class="wrap"><table id="aggregate">{_th(head)}<tbody>' + "".join(rows)
            + "</tbody></table></div>")


def _levels_table(doc, i, m) -> str:
    p = doc["parameters"]
    t = p["reference_threshold"]
    crits = p["criteria"]
    tiers = list(p.get("tiers") or ())      # class shares of the reference criterion
    tc = p.get("reference_criterion") if p.get("reference_criterion") in crits else crits[0]
    head = (["~level", "~kind", "faces", "vertices", "degenerate", "angle median (deg)",
             "angle p95 (deg)", "eta median", "bound median", "bound/eta median"]
            + [f"skip {CRIT_SHORT.get(c, c)} (%)" for c in crits]
            + [f"{name} {CRIT_SHORT.get(tc, tc)} (%)" for name in tiers]
            + [f"skip area {CRIT_SHORT.get(c, c)} (%)" for c in crits]
            + [f"false skip {CRIT_SHORT.get(c, c)} (%)" for c in crits if c != "bound"])
    rows = []
    for j, lv in enumerate(m["levels"]):
        b = ("meshes", i, "levels", j)
        d = ("meshes", i, "levels", j, "distributions")
        cells = [cell(lv["name"], _ptr(*b, "name"), "text"),
                 cell(lv["kind"], _ptr(*b, "kind"), "text"),
                 cell(lv["faces"], _ptr(*b, "faces"), "int"),
                 cell(lv["vertices"], _ptr(*b, "vertices"), "int"),
                 cell(lv["degenerate_faces"], _ptr(*b, "degenerate_faces"), "int"),
                 cell(lv["angle_median_deg"], _ptr(*b, "angle_median_deg"), "deg"),
                 cell(lv["angle_p95_deg"], _ptr(*b, "angle_p95_deg"), "deg")]
        for key in ("eta", "bound", "bound_over_eta"):
            cells.append(cell(lv["distributions"][key]["quantiles"]["p50"],
                              _ptr(*d, key, "quantiles", "p50")))
        for field in ("skip_rate", "skip_area_rate"):
            for c in crits:
                k = _rate_index(lv, c, t)
                cells.append(cell(lv["rates"][k][field], _ptr(*b, "rates", k, field), "pct"))
            if field == "skip_rate" and tiers:       # next to the skip rate: the classes
                k = _rate_index(lv, tc, t)
                shares = lv["rates"][k].get("tier_shares") or {}
                cells += [cell(shares.get(name), _ptr(*b, "rates", k, "tier_shares", name),
                               "pct") for name in tiers]
        for c in crits:
            if c != "bound":
                k = _rate_index(lv, c, t)
                cells.append(cell(lv["rates"][k]["false_skip_rate"],
                                  _ptr(*b, "rates", k, "false_skip_rate"), "pct"))
        rows.append("<tr>" + "".join(cells) + "</tr>")
    return (f'<div class="wrap"><table id="levels-{m["id"]}" class="sortable levels">'
            f'{_th(head)}<tbody>' + "".join(rows) + "</tbody></table></div>")


def _rates_table(doc, i, m) -> str:
    """Every criterion at every threshold of every level, folded: the values as JSON, the
    cells made by the page's script when it is first opened (module doc)."""
    head = ["~level", "~criterion", "threshold", "skipping faces", "skip (%)", "skip area (%)",
            "false skips", "false skip (%)"]
    names = [f for f, _ in RATES_FIELDS]
    data = {"base": _ptr("meshes", i, "levels"), "fields": [list(f) for f in RATES_FIELDS],
            "levels": [{"name": lv["name"], "rates": [[r[f] for f in names] for r in lv["rates"]]}
                       for lv in m["levels"]]}
    n = sum(len(lv["rates"]) for lv in m["levels"])
    text = json.dumps(data, separators=(",", ":"), allow_nan=False).replace("<", "\\u003c")
    return (f'<details class="rates"><summary>Every criterion at every threshold ({n} rows)'
            f'</summary><div class="wrap"><table id="rates-{m["id"]}" class="sortable rates">'
            f"{_th(head)}<tbody></tbody></table></div>"
            f'<script type="application/json" class="rates-data">{text}</script></details>')


def _timings_table(doc) -> str:
    rows = "".join(f'<tr><th class="t" scope="row">{esc(k)}</th>{cell(v, _ptr("timings", k), "sec")}</tr>'
                   for k, v in doc["timings"].items())
    return (f'<table id="timings"><thead><tr><th class="t">stage</th><th>seconds</th></tr>'
            f"</thead><tbody>{rows}</tbody></table>")


def _failures(doc) -> str:
    if not doc["failures"]:
        return "<p>No input failed.</p>"
    rows = "".join("<tr>" + cell(f["path"], _ptr("failures", i, "path"), "text")
                   + cell(f["reason"], _ptr("failures", i, "reason"), "text") + "</tr>"
                   for i, f in enumerate(doc["failures"]))
    return (f'<p class="fail">{len(doc["failures"])} input(s) could not be processed:</p>'
            f'<table id="failures"><thead><tr><th class="t">file</th><th class="t">reason</th>'
            f"</tr></thead><tbody>{rows}</tbody></table>")


def _pictures(m, images) -> str:
    out = []
    pics = m.get("pictures") or {}
    fl = pics.get("flags")
    if fl and fl.get("error"):
        out.append(f'<p class="note">Flag picture failed: {esc(fl["error"])}.</p>')
    if fl and "flags" in images:
        c = fl["counts"]
        cap = (f'Level {esc(fl["level"])}, {fl["faces"]:,} faces, threshold {fl["threshold"]:g} '
               f'({esc(fl["method"])}): {c["skip_both"]:,} skip with eta and bound, '
               f'{c["skip_bound_only"]:,} with bound only, {c["normalize"]:,} must normalize, '
               f'{c["undefined"]:,} degenerate or undefined.')
        out.append(f'<figure>{img_tag(images["flags"], "faces coloured by flag", lazy=True)}'
                   f"<figcaption>{cap}</figcaption></figure>")
    names = {"exact": "reference (exact normalization)", "adaptive": "adaptive (baked flags)",
             "error": "error heat map", "flags": "renderer: faces by flag"}
    rend = pics.get("render") or {}
    met = (rend.get("metrics") or {}).get("adaptive") or {}
    t = rend.get("threshold")
    vmax = met.get("max_rel_error")
    notes = {
        "exact": "Software renderer, default light and camera, ambient + Lambert diffuse, "
                 "every pixel renormalized (sqrt and divide).",
        "adaptive": (f"Renormalized only on the faces the bake flags at threshold {t:g} "
                     "(eta, no scene; faces with a specular material, e.g. derived from glTF "
                     "metallic-roughness, also need the specular budget); no normalization "
                     "elsewhere." if t is not None else ""),
        "error": ("Relative error |I - I_ref| / I_ref of adaptive against the reference, "
                  "linear colour scale (inferno) from 0 (black) to its largest value, "
                  f"{vmax:.3g} (yellow)." if vmax is not None else ""),
        "flags": "Orange: the face normalizes (normalize = 1); blue: it skips.",
    }
    for key, label in names.items():
        if f"render_{key}" in images:
            cap = f"<b>{esc(label)}</b>. {esc(notes[key])}" if notes[key] else esc(label)
            out.append(f'<figure>{img_tag(images[f"render_{key}"], label, lazy=True)}'
                       f"<figcaption>{cap}</figcaption></figure>")
    if rend and not rend.get("available", False):
        out.append(f'<p class="note">Shading simulator: {esc(rend.get("note", ""))}.</p>')
    for w in rend.get("warnings") or ():
        out.append(f'<p class="note">Shading simulator: {esc(w)}.</p>')
    return "".join(out)


def _render_table(i, m) -> str:
    """The renderer's error metrics of each method against the reference (report.json)."""
    metrics = ((m.get("pictures") or {}).get("render") or {}).get("metrics") or {}
    if not metrics:
        return ""
    head = ["~method", "max rel. error", "mean rel. error", "pixels off by >= 1/2 level (%)",
            "8-bit pixels that differ (%)", "PSNR (dB)", "pixels breaking the bound",
            "faces skipping (%)", "shading (ms)"]
    rows = []
    for name, e in metrics.items():
        b = ("meshes", i, "pictures", "render", "metrics", name)
        rows.append("<tr>" + "".join([
            f'<th class="t" scope="row">{esc(name)}</th>',
            cell(e.get("max_rel_error"), _ptr(*b, "max_rel_error")),
            cell(e.get("mean_rel_error"), _ptr(*b, "mean_rel_error")),
            cell(e.get("frac_half_level"), _ptr(*b, "frac_half_level"), "pct"),
            cell(e.get("frac_8bit_differs"), _ptr(*b, "frac_8bit_differs"), "pct"),
            cell(e.get("psnr_db"), _ptr(*b, "psnr_db"), "deg"),
            cell(e.get("bound_violations"), _ptr(*b, "bound_violations"), "int"),
            cell(e.get("skip_rate"), _ptr(*b, "skip_rate"), "pct"),
            cell(e.get("ms"), _ptr(*b, "ms"), "deg")]) + "</tr>")
    return ("<p>Renderer, each method against the reference over the same pixels; a pixel "
            "breaks the bound when its measured diffuse error of skipping exceeds its face's "
            "<code>bound</code>.</p>"
            f'<div class="wrap"><table id="render-{m["id"]}">{_th(head)}<tbody>'
            + "".join(rows) + "</tbody></table></div>")


def _bench(doc, figures) -> str:
    """The shading benchmark (``--bench shading.json``): its plot and its pooled set's table."""
    b = doc.get("bench")
    if not b:
        return ""
    res = b["shading"]
    k = next((j for j, x in enumerate(res["sets"]) if x.get("name") == "all"), len(res["sets"]) - 1)
    s = res["sets"][k]
    head = ["~method", "ns per fragment (best)", "overhead vs none (ns)", "diffuse max",
            "diffuse mean", "specular n=8 max", "n=32 max", "n=128 max", "fragments skipping (%)"]
    rows = []
    for name, e in s["methods"].items():
        base = ("bench", "shading", "sets", k, "methods", name)
        spec = e.get("specular") or {}
        rows.append("<tr>" + "".join([
            f'<th class="t" scope="row">{esc(name)}</th>',
            cell(e.get("ns_per_fragment_best"), _ptr(*base, "ns_per_fragment_best"), "deg"),
            cell(e.get("overhead_best_ns"), _ptr(*base, "overhead_best_ns"), "deg"),
            cell((e.get("diffuse") or {}).get("max"), _ptr(*base, "diffuse", "max")),
            cell((e.get("diffuse") or {}).get("mean"), _ptr(*base, "diffuse", "mean"))]
            + [cell((spec.get(n) or {}).get("max"), _ptr(*base, "specular", n, "max"))
               for n in ("8", "32", "128")]
            + [cell(e.get("skip_rate_fragments"), _ptr(*base, "skip_rate_fragments"), "pct")])
            + "</tr>")
    mach = res.get("machine") or {}
    src = f' (<code>{esc(b["source"])}</code>)' if b.get("source") else ""
    parts = ['<h2 id="bench-section">Shading benchmark</h2>',
             f"<p>Per-fragment cost and error of each normalization method{src}: set "
             f'<code>{esc(s.get("name"))}</code>, {s.get("n_fragments", 0):,} fragments of '
             f'{s.get("n_faces", 0):,} faces, one thread on {esc(mach.get("processor", "?"))}. '
             "Errors are relative intensity errors against exact normalization on the "
             "fragments where the term is visible; timings are measurements of that run, not "
             "of this page.</p>"]
    if "bench_shading" in figures:
        parts.append(f'<figure>{img_tag(figures["bench_shading"], "shading error against time")}'
                     "<figcaption>Error against time per fragment (log axes), Pareto front "
                     "dashed; squares: adaptive at each threshold.</figcaption></figure>")
    parts.append(f'<div class="wrap"><table id="bench-shading">{_th(head)}<tbody>'
                 + "".join(rows) + "</tbody></table></div>")
    return "".join(parts)


def _downstream(doc) -> str:
    """The survival matrix (``--downstream``): per encoding and downstream step, the share of
    faces whose flag survived and the skip faces ``meshtool verify`` finds unsafe after it."""
    d = doc.get("downstream")
    if not d:
        return ""
    head = ["~encoding"] + [f"~{s}" for s in d["steps"]]
    rows = []
    for row in d["rows"]:
        rows.append("<tr>" + f'<th class="t" scope="row">{esc(row)}</th>' + "".join(
            cell(d["table"][row][step]["text"], _ptr("downstream", "table", row, step, "text"),
                 "text") for step in d["steps"]) + "</tr>")
    missing = sorted({c["reason"] for r in d["table"].values() for c in r.values()
                      if c.get("status") == "tool missing" and c.get("reason")})
    src = f' (<code>{esc(d["source"])}</code>)' if d.get("source") else ""
    secs = (d.get("seconds") or {}).get("total")
    parts = ['<h2 id="downstream-section">Downstream survival</h2>',
             f"<p>Each of {len(d.get('inputs', []))} file(s){src} baked in each encoding, then "
             "passed through each downstream step: <em>survived %</em> is the share of the "
             "step's output faces that still carry the bake's flag at their place, "
             "<em>unsafe</em> the skip faces <code>meshtool verify</code> finds above the "
             "threshold in the step's output (<code>-</code>: no flag left to verify); n/a: "
             "the tool does not read the encoding"
             + (f"; {secs:.1f} s in all" if isinstance(secs, (int, float)) else "")
             + ". Per file in <code>report.json</code> (<code>downstream.cells</code>).</p>",
             f'<div class="wrap"><table id="downstream-table">{_th(head)}<tbody>'
             + "".join(rows) + "</tbody></table></div>"]
    if missing:
        parts.append('<p class="note">Tools missing: ' + "; ".join(esc(m) for m in missing)
                     + ".</p>")
    return "".join(parts)


def _headline(doc) -> str:
    """The claim in one table: pooled skip rate in the sparsest and the densest face bin."""
    h = doc["library"].get("headline")
    if not h:
        return ""
    base = ("library", "headline")
    rows = []
    for c, r in h["skip_rate"].items():
        rows.append(f'<tr><th class="t" scope="row">{esc(CRIT_SHORT.get(c, c))}</th>'
                    + cell(r["sparsest"], _ptr(*base, "skip_rate", c, "sparsest"), "pct")
                    + cell(r["densest"], _ptr(*base, "skip_rate", c, "densest"), "pct") + "</tr>")
    sp, de = h["sparsest"], h["densest"]
    span = lambda b: f'{b["faces_lo"]:,.0f} to {b["faces_hi"]:,.0f} faces' if b["faces_hi"] \
        else f'{b["faces_lo"]:,.0f} faces or more'
    return (f'<p><b>Skip rate at threshold {h["threshold"]:g}, every level of every mesh pooled: '
            f'sparsest levels ({span(sp)}, {sp["levels"]} levels) against densest '
            f'({span(de)}, {de["levels"]} levels).</b></p>'
            '<table id="headline"><thead><tr><th class="t">criterion</th>'
            "<th>sparsest</th><th>densest</th></tr></thead><tbody>" + "".join(rows)
            + "</tbody></table>")


def render_page(doc: dict, figures: dict, images: dict) -> str:
    """The whole page.

    Parameters
    ----------
    doc : dict
        The report document (``report.json``).
    figures : dict[str, Picture or bytes]
        Library plots: ``"skip"``, ``"false_skip"``, ``"conservative"``; ``"bench_shading"``
        with a benchmark in ``doc["bench"]``. A :class:`Picture` is linked, bytes (PNG) are
        embedded.
    images : dict[str, dict[str, Picture or bytes]]
        Per mesh id: ``"skip"``, ``"dist"`` plots and pictures (``"flags"``, ``"render_*"``).
    """
    p = doc["parameters"]
    t = p["reference_threshold"]
    parts = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
             '<meta name="viewport" content="width=device-width, initial-scale=1">',
             "<title>meshtool report: skip rate against mesh density</title>",
             f"<style>{CSS}</style></head><body>",
             "<h1>Skip rate against mesh density</h1>",
             f'<p>meshtool {esc(doc["meshtool_version"])}, {esc(doc["created_utc"])}: '
             f'{len(doc["meshes"])} mesh(es), {len(doc["failures"])} failure(s). '
             "A face may skip renormalizing its interpolated normal when its criterion is at "
             "most the threshold (relative diffuse error budget). <code>bound</code> is the "
             "exact worst error of a face; a false skip is a face a criterion lets skip whose "
             "bound is above the threshold. Normals: "
             f'{esc(p.get("normals_policy") or p.get("normals", ""))}. All numbers are in '
             "<code>report.json</code>.</p>",
             ("" if doc["renderer"].get("available") else
              f'<p class="note">Shading simulator: {esc(doc["renderer"].get("note", ""))}.</p>'),
             f'<p>Thresholds: {esc(", ".join(f"{x:g}" for x in p["thresholds"]))}; '
             f"plots and tables use {t:g} unless they say otherwise.</p>",
             _headline(doc),
             "<h2 id=\"library-section\">Library</h2>",
             f'<figure>{img_tag(figures["skip"], "skip rate against face count")}'
             "<figcaption>Skip rate against face count per criterion: one line per mesh "
             "(its levels), black: the library pooled by face count.</figcaption></figure>",
             _aggregate_table(doc), _library_table(doc),
             f'<figure>{img_tag(figures["false_skip"], "false-skip rates")}'
             "<figcaption>False skips of the approximations (the linear form is expected to "
             "show many).</figcaption></figure>",
             f'<figure>{img_tag(figures["conservative"], "bound over eta")}'
             "<figcaption>How conservative eq. (1) is against the exact bound.</figcaption>"
             "</figure>",
             "<h3>Failures</h3>", _failures(doc)]
    for i, m in enumerate(doc["meshes"]):
        imgs = images.get(m["id"], {})
        parts.append(f'<section class="mesh"><h2 id="{m["id"]}">{esc(m["name"])}</h2>')
        parts.append(f'<p><code>{esc(m["path"])}</code></p>')
        for note in m.get("notes", []):
            parts.append(f'<p class="note">{esc(note)}</p>')
        parts.append(_pictures(m, imgs))
        parts.append(_render_table(i, m))
        parts.append(_levels_table(doc, i, m))
        parts.append(_rates_table(doc, i, m))
        if "skip" in imgs:
            parts.append(f'<figure>{img_tag(imgs["skip"], "skip rate per threshold", lazy=True)}'
                         "<figcaption>Skip rate against face count, a line per threshold."
                         "</figcaption></figure>")
        if "dist" in imgs:
            parts.append(f'<figure>{img_tag(imgs["dist"], "distributions per level", lazy=True)}'
                         "<figcaption>Distribution of eta, bound and bound / eta per level."
                         "</figcaption></figure>")
        parts.append("</section>")
    parts.append(_bench(doc, figures))
    parts.append(_downstream(doc))
    parts += ["<h2>Time</h2>", _timings_table(doc), f"<script>{JS}</script>", "</body></html>"]
    return "\n".join(parts)
