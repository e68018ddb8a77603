"""One self-contained HTML report: the run's name and verdict first, then the pictures, then the figures.

Order (what a reader wants first): the name and the mission's criteria, pass or fail (summary.json);
the plots, the replay and the per-vehicle timelines; the figures table; then, folded in <details>,
the state of every log file, the health of every link and the mission file. Blocks that do not apply
to a run (no telemetry, no mission, no criteria) are left out, not shown empty. No external file,
script or style sheet: the report can be mailed or archived alone.
"""

from __future__ import annotations

import base64
import html
import json
from collections.abc import Callable, Sequence
from pathlib import Path

from flock_mav.review import replay
from flock_mav.review.analyze import Review
from flock_mav.review.table import Row, perception_rows, rows
from flock_mav.review.verdict import Verdict, verdict

_STYLE = """
* { box-sizing: border-box; }
body { font-family: system-ui, -apple-system, "Segoe UI", sans-serif; margin: 0; padding: 16px 24px; color: #1d2430;
       background: #f4f6f9; }
main { max-width: 1400px; margin: 0 auto; }
h1 { font-size: 1.6em; margin: 0; display: flex; align-items: center; gap: 0.6em; flex-wrap: wrap; }
h2 { font-size: 1.15em; margin: 1.2em 0 0.5em 0; }
h3 { font-size: 0.95em; margin: 0.2em 0 0.3em 0; color: #3b4656; }
.verdict { background: #fff; border-left: 8px solid #8a94a3; border-radius: 6px; padding: 12px 18px;
           box-shadow: 0 1px 3px rgba(0,0,0,.08); margin-bottom: 14px; }
.verdict.pass { border-left-color: #1f9d55; } .verdict.fail { border-left-color: #d0342c; }
.badge { font-size: 0.7em; padding: 0.15em 0.6em; border-radius: 4px; color: #fff; background: #8a94a3;
         letter-spacing: 0.05em; }
.pass .badge { background: #1f9d55; } .fail .badge { background: #d0342c; }
.sub { color: #4a5566; margin: 0.35em 0 0.5em 0; font-size: 0.92em; }
.criteria { display: grid; grid-template-columns: max-content max-content 1fr; gap: 2px 12px; font-size: 0.88em; }
.criteria .ok { color: #1f9d55; font-weight: 600; } .criteria .no { color: #d0342c; font-weight: 600; }
.criteria .nj { color: #8a94a3; font-weight: 600; }
.criteria .v { color: #3b4656; }
.notes { color: #a3350f; font-size: 0.88em; margin: 0.4em 0 0 0; }
.plots { display: grid; grid-template-columns: 1fr 1fr; gap: 12px; align-items: start; }
.card { background: #fff; border-radius: 6px; padding: 8px; box-shadow: 0 1px 3px rgba(0,0,0,.08); }
.plots .card.tall { grid-row: span 2; }
.card img { width: 100%; display: block; }
.wide { margin-top: 12px; }
table { border-collapse: collapse; margin: 0.3em 0 1em 0; font-size: 0.86em; background: #fff; }
td, th { border: 1px solid #d8dde4; padding: 0.2em 0.6em; text-align: left; vertical-align: top; }
th.section { background: #e9edf2; }
details { background: #fff; border-radius: 6px; padding: 6px 12px; margin: 8px 0;
          box-shadow: 0 1px 3px rgba(0,0,0,.08); }
summary { cursor: pointer; font-weight: 600; }
pre { background: #f6f7f9; padding: 0.8em; overflow-x: auto; font-size: 0.82em; }
.warn { color: #a00; }
"""

_PROBE = """
(function () {  // where each block landed, for browser tests and anyone checking the layout
  function mark() {
    document.querySelectorAll('[data-probe]').forEach(function (e) {
      var r = e.getBoundingClientRect();
      e.setAttribute('data-top', Math.round(r.top + window.scrollY));
      e.setAttribute('data-bottom', Math.round(r.bottom + window.scrollY));
      e.setAttribute('data-height', Math.round(r.height));
    });
    document.body.setAttribute('data-viewport', window.innerWidth + 'x' + window.innerHeight);
  }
  window.addEventListener('load', function () {  // how long the page took to load, by its own clock
    document.body.setAttribute('data-load-ms', Math.round(window.performance.now()));
  });
  window.addEventListener('load', mark);
  window.addEventListener('resize', mark);
})();
"""

_TALL = ("trajectories",)
"""Plots drawn tall: they span two rows of the picture grid."""
_OWN_BLOCK = ("timeline",)
"""Plots shown in their own picture block (timeline_picture), not in the grid."""

Picture = Callable[[Review, int, dict[str, bytes]], str | None]
"""A block of the pictures section (the replay, the timelines) for (the run, its index, its plots): HTML,
or None when it does not apply."""


def replay_picture(rv: Review, index: int, images: dict[str, bytes]) -> str | None:
    """The embedded replay (None when the run has no positions to replay)."""
    if not rv.record.tracks:
        return None
    return replay.block(replay.replay_data(rv), index=index)


TEXTS_SHOWN = 12
"""STATUSTEXT lines shown unfolded; more are folded."""


def _img(key: str, data: bytes) -> str:
    b64 = base64.b64encode(data).decode("ascii")
    return f"<img alt='{_esc(key)}' src='data:image/png;base64,{b64}'>"


def timeline_picture(rv: Review, index: int, images: dict[str, bytes]) -> str | None:
    """The timeline plot, each vehicle's flight modes (mode, from, to, duration, as mavflightmodes lists
    them) and every STATUSTEXT (None for runs without MAVLink heartbeats)."""
    tls = rv.record.timelines
    if not tls:
        return None
    plot = (f"<div class='card' data-probe='plot-timeline'>{_img('timeline', images['timeline'])}</div>"
            if "timeline" in images else "")
    rows_ = []
    for v in sorted(tls):
        tl = tls[v]
        for mode, a, b in tl.mode_spans():
            rows_.append(f"<tr data-sysid='{tl.sysid}' data-mode='{_esc(mode)}'><td>sysid {tl.sysid}</td>"
                         f"<td>{_esc(mode)}</td><td>{a:.2f}</td><td>{b:.2f}</td><td>{b - a:.2f} s</td></tr>")
    modes = (f"{plot}<details data-probe='modes'><summary>Flight modes per vehicle "
             f"({len(rows_)} stretches)</summary><table><tr><th>vehicle</th><th>mode</th><th>from (s)</th>"
             f"<th>to (s)</th><th>for</th></tr>{''.join(rows_)}</table></details>")
    texts = sorted((t, tl.sysid, sev, text) for tl in tls.values() for t, sev, text in tl.texts)
    if not texts:
        return modes
    from flock_mav.review.timeline import SEVERITY

    body = "".join(f"<tr data-sysid='{sid}'><td>{t:.2f}</td><td>sysid {sid}</td>"
                   f"<td>{_esc(SEVERITY[sev] if 0 <= sev < len(SEVERITY) else sev)}</td><td>{_esc(text)}</td></tr>"
                   for t, sid, sev, text in texts)
    head = "<tr><th>t (s)</th><th>vehicle</th><th>severity</th><th>text</th></tr>"
    fold = len(texts) > TEXTS_SHOWN
    return (f"{modes}<details data-probe='statustext'{'' if fold else ' open'}><summary>STATUSTEXT: "
            f"{len(texts)} messages</summary><table>{head}{body}</table></details>")


PICTURES: tuple[Picture, ...] = (replay_picture, timeline_picture)
"""The picture blocks `flock-mav review --html` adds after the plots."""


def _esc(s: object) -> str:
    return html.escape(str(s))


def verdict_block(v: Verdict) -> str:
    """The heading: the name, PASS/FAIL (or "no criteria"), one line about the run, each criterion."""
    cls, badge = {True: ("pass", "PASS"), False: ("fail", "FAIL"), None: ("none", "no criteria")}[v.ok]
    out = [f"<section class='verdict {cls}' id='verdict' data-probe='verdict' data-ok='{_esc(v.ok)}'>",
           f"<h1>{_esc(v.name)} <span class='badge'>{badge}</span></h1>", f"<p class='sub'>{_esc(v.subtitle)}</p>"]
    if v.criteria:
        out.append("<div class='criteria'>")
        for c in v.criteria:
            mark = ("<span class='nj'>&#8211; not judged</span>" if c.ok is None
                    else "<span class='ok'>&#10003; pass</span>" if c.ok else "<span class='no'>&#10007; FAIL</span>")
            out.append(f"<div data-criterion='{_esc(c.name)}' data-ok='{_esc(c.ok)}'>{mark}</div>"
                       f"<div>{_esc(c.name.replace('_', ' '))}</div><div class='v'>{_esc(c.value)}</div>")
        out.append("</div>")
    elif v.ok is None:
        out.append("<p class='sub'>No summary.json from the mission runner: no mission criteria to judge this run "
                   "by; its figures follow.</p>")
    if v.notes:
        out.append("<p class='notes'>" + "<br>".join(_esc(n) for n in v.notes) + "</p>")
    out.append("</section>")
    return "\n".join(out)


def _plots_block(images: dict[str, bytes], pictures: Sequence[Picture]) -> str:
    """The grid of plots: the trajectories tall on the left, the time plots beside them."""
    shown = {k: v for k, v in images.items() if not (k in _OWN_BLOCK and timeline_picture in pictures)}
    if not shown:
        return ""
    out = ["<div class='plots' data-probe='plots'>"]
    for key in sorted(shown, key=lambda k: k not in _TALL):
        tall = " tall" if key in _TALL and len(shown) > 2 else ""
        out.append(f"<div class='card{tall}' data-probe='plot-{_esc(key)}'>{_img(key, shown[key])}</div>")
    out.append("</div>")
    return "\n".join(out)


def _is_detail(row: Row) -> bool:
    """Rows folded away: each log file's state and each link's health."""
    sec, name, _ = row
    return sec.startswith("link ") or (sec == "run" and name.startswith(("log ", "note ")))


_TRUTH_ONLY = (("run", "crashes"), ("safety", "collisions reported by the log"))
"""Rows only a log with the simulator's ground truth (or an engine trace) can fill: another tool's log
has no crash or collision events, so "none" and "0" would claim what it cannot know."""


def _applies(row: Row, rv: Review) -> bool:
    """False for rows that do not apply to this run's logs (left out of the report, not shown empty)."""
    rec = rv.record
    has_truth = rec.source == "engine trace" or rec.sim_epoch_s is not None or bool(rec.crashes or rec.collisions)
    return has_truth or (row[0], row[1]) not in _TRUTH_ONLY


def _short_source(row: Row, rv: Review) -> Row:
    """The source row names the kind and the number of files (the files are listed in the folded logs)."""
    sec, name, _ = row
    if (sec, name) != ("run", "source") or len(rv.record.paths) <= 2:
        return row
    return sec, name, f"{rv.record.source}: {len(rv.record.paths)} files (listed under Logs)"


def _table(per_run: Sequence[list[Row]], titles: Sequence[str]) -> str:
    keys: list[tuple[str, str]] = []
    vals = []
    for rs in per_run:
        d = {}
        for s, n, v in rs:
            if (s, n) not in keys:
                keys.append((s, n))
            d[(s, n)] = v
        vals.append(d)
    if not keys:
        return ""
    out = ["<table>"]
    if len(per_run) > 1:
        out.append("<tr><th></th>" + "".join(f"<th>{_esc(t)}</th>" for t in titles) + "</tr>")
    for sec in dict.fromkeys(s for s, _ in keys):
        out.append(f"<tr><th class='section' colspan='{len(per_run) + 1}'>{_esc(sec)}</th></tr>")
        for s, n in keys:
            if s == sec:
                cells = "".join(f"<td>{_esc(d.get((s, n), '-'))}</td>" for d in vals)
                out.append(f"<tr><td>{_esc(n)}</td>{cells}</tr>")
    out.append("</table>")
    return "\n".join(out)


def _logs_block(rv: Review) -> str:
    notes = rv.record.notes
    if not notes and not rv.record.remarks:
        return ""
    bad = sum(1 for n in notes if n.status != "complete" or n.skipped_bytes)
    head = f"Logs: {len(notes)} file{'' if len(notes) == 1 else 's'}" + (f", {bad} damaged" if bad else
                                                                         ", all complete")
    out = [f"<details data-probe='logs'{' open' if bad else ''}><summary>{_esc(head)}</summary><table>"]
    for note in notes:
        cls = "" if note.status == "complete" and not note.skipped_bytes else " class='warn'"
        out.append(f"<tr{cls}><td>{_esc(Path(note.path).name)}</td><td>{_esc(note.status)}</td>"
                   f"<td>{note.records} records</td><td>{_esc(note.detail)}</td></tr>")
    out.append("</table>")
    out.extend(f"<p>{_esc(r)}</p>" for r in rv.record.remarks)
    out.append("</details>")
    return "\n".join(out)


def _links_block(rv: Review) -> str:
    link_rows = [r for r in rows(rv.metrics) if r[0].startswith("link ")]
    if not link_rows:
        return ""
    n = len(rv.metrics.get("links") or [])
    return (f"<details data-probe='links'><summary>Link health: {n} links</summary>"
            f"{_table([link_rows], [''])}</details>")


def _mission_block(rv: Review) -> str:
    rec = rv.record
    if rec.mission_text:
        return (f"<details data-probe='mission'><summary>Mission file</summary><pre>{_esc(rec.mission_text)}</pre>"
                "</details>")
    if rec.algorithm is None:
        return ""  # a foreign log: no settings of ours to show
    cfg = {"algorithm": rec.algorithm, "model": rec.model, "k": rec.k, "params": rec.params, "robots": len(rec.robots),
           "crashes": [[c.robot, c.t] for c in rec.crashes], "obstacles": [repr(o) for o in rec.obstacles],
           "path": rec.path}
    return (f"<details data-probe='mission'><summary>The run's own settings (no mission file)</summary>"
            f"<pre>{_esc(json.dumps(cfg, indent=2, default=str))}</pre></details>")


def _perception_block(rv: Review) -> str:
    tele = perception_rows(rv.metrics)
    if not tele:  # telemetry runs only
        return ""
    pe = rv.metrics["perception"]
    body = "".join(f"<tr><td>{_esc(n)}</td><td>{_esc(v)}</td></tr>" for _, n, v in tele)
    return f"<h3>telemetry perception</h3><p>{_esc(pe['stale_rule'])}</p><table>{body}</table>"


def report(reviews: Sequence[Review], pngs: Sequence[dict[str, bytes]], title: str | None = None,
           pictures: Sequence[Picture] = ()) -> str:
    """The HTML text for one or more reviewed runs, their rendered plots and extra picture blocks."""
    verdicts = [verdict(rv.record) for rv in reviews]
    title = title or (verdicts[0].name if len(verdicts) == 1 else " vs ".join(v.name for v in verdicts))
    parts = [f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>{_esc(title)}</title>"
             f"<meta name='viewport' content='width=device-width'><style>{_STYLE}{replay.style()}</style></head>"
             "<body><main>"]
    for i, (rv, v, images) in enumerate(zip(reviews, verdicts, pngs, strict=True)):
        parts.append(verdict_block(v))
        parts.append(_plots_block(images, pictures))
        for picture in pictures:
            block = picture(rv, i, images)
            if block:
                parts.append(f"<div class='wide'>{block}</div>")
    per_run = [[_short_source(r, rv) for r in rows(rv.metrics) if not _is_detail(r) and _applies(r, rv)]
               for rv in reviews]
    parts.append("<h2 data-probe='figures'>Figures</h2>")
    parts.append(_table(per_run, [v.name for v in verdicts]))
    for rv, v in zip(reviews, verdicts, strict=True):
        if len(reviews) > 1:
            parts.append(f"<h2>{_esc(v.name)}</h2>")
        parts.extend(b for b in (_perception_block(rv), _logs_block(rv), _links_block(rv), _mission_block(rv)) if b)
    parts.append(f"</main><script>{_PROBE}</script><script>{replay.script()}</script></body></html>")
    return "\n".join(parts)
