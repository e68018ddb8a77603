"""One self-contained HTML report: the table, the plots (embedded PNG data), the mission, the logs' state.

No external file, script or style sheet: the report can be mailed or archived alone.
"""

from __future__ import annotations

import base64
import html
import json
from collections.abc import Sequence
from pathlib import Path

from flock_mav.review.analyze import Review
from flock_mav.review.table import perception_rows, rows

_STYLE = """
body { font-family: sans-serif; margin: 2em; max-width: 1100px; color: #222; }
table { border-collapse: collapse; margin: 0.5em 0 1.5em 0; font-size: 0.9em; }
td, th { border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: left; vertical-align: top; }
th.section { background: #eee; }
pre { background: #f6f6f6; padding: 0.8em; overflow-x: auto; font-size: 0.85em; }
.warn { color: #a00; }
img { max-width: 100%; border: 1px solid #ddd; margin: 0.3em 0; }
"""


def _table(reviews: Sequence[Review]) -> str:
    per = [rows(r.metrics) for r in reviews]
    keys: list[tuple[str, str]] = []
    vals = []
    for rs in per:
        d = {}
        for s, n, v in rs:
            if (s, n) not in keys:
                keys.append((s, n))
            d[(s, n)] = v
        vals.append(d)
    out = ["<table>"]
    if len(reviews) > 1:
        heads = "".join(f"<th>{html.escape(', '.join(Path(p).name for p in r.record.paths))}</th>" for r in reviews)
        out.append(f"<tr><th></th>{heads}</tr>")
    sections = list(dict.fromkeys(s for s, _ in keys))
    for sec in sections:
        out.append(f"<tr><th class='section' colspan='{len(reviews) + 1}'>{html.escape(sec)}</th></tr>")
        for s, n in keys:
            if s == sec:
                cells = "".join(f"<td>{html.escape(d.get((s, n), '-'))}</td>" for d in vals)
                out.append(f"<tr><td>{html.escape(n)}</td>{cells}</tr>")
    out.append("</table>")
    return "\n".join(out)


def report(reviews: Sequence[Review], pngs: Sequence[dict[str, bytes]], title: str = "flock-mav review") -> str:
    """The HTML text for one or more reviewed runs and their rendered plots."""
    parts = [f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
             f"<style>{_STYLE}</style></head><body>", f"<h1>{html.escape(title)}</h1>"]
    parts.append("<h2>Figures</h2>")
    parts.append(_table(reviews))
    for rv, images in zip(reviews, pngs, strict=True):
        name = ", ".join(Path(p).name for p in rv.record.paths)
        parts.append(f"<h2>{html.escape(name)}</h2>")
        for note in rv.record.notes:
            cls = "" if note.status == "complete" and not note.skipped_bytes else " class='warn'"
            parts.append(f"<p{cls}><b>{html.escape(Path(note.path).name)}</b>: {html.escape(note.status)}: "
                         f"{html.escape(note.detail)}</p>")
        for remark in rv.record.remarks:
            parts.append(f"<p>{html.escape(remark)}</p>")
        tele = perception_rows(rv.metrics)
        if tele:  # telemetry runs only
            pe = rv.metrics["perception"]
            parts.append("<h3>telemetry perception</h3>")
            parts.append(f"<p>{html.escape(pe['stale_rule'])}</p><table>")
            parts.extend(f"<tr><td>{html.escape(n)}</td><td>{html.escape(v)}</td></tr>" for _, n, v in tele)
            parts.append("</table>")
        for key, data in images.items():
            b64 = base64.b64encode(data).decode("ascii")
            parts.append(f"<h3>{html.escape(key)}</h3><img alt='{html.escape(key)}' src='data:image/png;base64,{b64}'>")
        parts.append("<h3>mission</h3>")
        if rv.record.mission_text:
            parts.append(f"<pre>{html.escape(rv.record.mission_text)}</pre>")
        else:
            cfg = {"algorithm": rv.record.algorithm, "model": rv.record.model, "k": rv.record.k,
                   "params": rv.record.params, "robots": len(rv.record.robots),
                   "crashes": [[c.robot, c.t] for c in rv.record.crashes],
                   "obstacles": [repr(o) for o in rv.record.obstacles], "path": rv.record.path}
            parts.append("<p>No mission file; the run's own settings:</p>")
            parts.append(f"<pre>{html.escape(json.dumps(cfg, indent=2, default=str))}</pre>")
    parts.append("</body></html>")
    return "\n".join(parts)
