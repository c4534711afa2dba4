"""The report page: one self-contained HTML file (the PNGs sit beside it in the same folder)."""
from __future__ import annotations

import html


def _e(x) -> str:
    return html.escape(str(x))


def render_page(meta: dict, results: list) -> str:
    """meta: profile, seed, methods, durations, robot, command, date; results: [(Section, SectionResult)]."""
    out = ["<!DOCTYPE html>", "<html><head><meta charset='utf-8'><title>DRAGON: the paper's figures beside ours"
           "</title><style>body{font-family:sans-serif;max-width:1200px;margin:auto}table{border-collapse:collapse;"
           "width:100%}td,th{border:1px solid #bbb;padding:4px 6px;vertical-align:top;font-size:13px}"
           "th{background:#eee}img{max-width:100%}.ok{color:#060}.bad{color:#a00}</style></head><body>",
           "<h1>DRAGON (Zhao et al., IJRR): the paper's figures beside ours</h1>",
           "<h2>Run</h2><table>"]
    for k in ("command", "profile", "seed", "methods", "durations", "robot", "date"):
        out.append(f"<tr><th>{_e(k)}</th><td>{_e(meta.get(k))}</td></tr>")
    out.append("</table><h2>Summary</h2><table><tr><th>section</th><th>figure</th><th>ours</th><th>paper</th>"
               "<th>verdict</th></tr>")
    for sec, res in results:
        for r in res.rows:
            cls = "ok" if r.verdict.startswith(("agrees", "at or below", "meets")) else "bad" \
                if r.verdict.startswith(("differs", "above", "did not", "below", "lower")) else ""
            out.append(f"<tr><td>{_e(sec.paper_ref)}</td><td>{_e(r.figure)}</td><td>{_e(r.ours)}</td>"
                       f"<td>{_e(r.paper)}</td><td class='{cls}'>{_e(r.verdict)}</td></tr>")
    out.append("</table>")
    for sec, res in results:
        out.append(f"<h2 id='{_e(sec.name)}'>{_e(sec.title)} <small>({_e(sec.paper_ref)})</small></h2>")
        for n in res.notes:
            out.append(f"<p>{_e(n)}</p>")
        for f in res.figures:
            out.append(f"<figure><img src='{_e(f.path)}' alt='{_e(f.caption)}'><figcaption>{_e(f.caption)}"
                       f"</figcaption></figure>")
    out.append("</body></html>")
    return "\n".join(out) + "\n"
