"""The terminal table: the key figures of one run, or of several side by side (`--compare`).

Rows are (section, figure, value) built from the metrics document only, so the table, the HTML
report and metrics.json never disagree.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

Row = tuple[str, str, str]


def _num(v: Any, unit: str = "", digits: int = 4) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "NO"
    s = f"{v:.{digits}g}" if isinstance(v, float) else str(v)
    return f"{s} {unit}".rstrip()


def _t(m: dict[str, Any]) -> str:
    """The run's time unit as shown after a number ("" for the engine's dimensionless time)."""
    return "s" if m.get("time_unit") == "s" else ""


def _at(v: Any, tu: str, handover: float | None = None) -> str:
    """A time, labelled with its base: mission time (0 at `handover`) when the run has one, else log time
    (engine traces: their own time)."""
    if v is None:
        return "t = -"
    if tu != "s":
        return f"t = {_num(v, tu)}"
    if handover is None:
        return f"log t = {_num(v, tu)}"
    return f"mission t = {_num(round(v - handover, 3), tu)}"


def _who(r: Any) -> str:
    """A vehicle of a MAVLink run as users see it: its system id, then its 0-based index."""
    return f"sysid {r + 1} (index {r})" if isinstance(r, int) else str(r)


def rows(m: dict[str, Any]) -> list[Row]:
    """The table rows of one run's metrics."""
    tu = _t(m)
    base: float | None = m.get("handover_t") if tu == "s" else None
    mav = tu == "s"
    name_of = _who if mav else str
    out: list[Row] = []
    run = "run"
    out.append((run, "source", f"{m['source']}: {', '.join(Path(p).name for p in m['paths'])}"))
    if m.get("algorithm"):
        out.append((run, "algorithm", f"{m['algorithm']} ({m.get('model') or '?'}, k = {m.get('k')})"))
    out.append((run, "robots", str(m["robots"])))
    if m.get("perception"):
        out.append((run, "perception", perception_source(m["perception"])))
    out.append((run, "duration", _num(m["duration"], tu or "engine time units")))
    if mav:
        times = ("mission time: 0 at the handover, log t " + _num(m["handover_t"], "s")
                if m.get("handover_t") is not None else "log time: 0 at the first record (no handover known)")
        out.append((run, "times", times))
    crashes = ", ".join(f"{name_of(c['robot'])} at {_at(c['t'], tu, base)}" if mav else f"{c['robot']}@{c['t']:.4g}"
                        for c in m["crashes"]) or "none"
    out.append((run, "crashes", crashes))
    for c in m.get("corruptions", []):
        who = ", ".join(str(r) for r in c["robots"]) or "all"
        out.append((run, "memory corruption", f"case {c['case']} in [{_num(c['start_t'])}, {_num(c['end_t'])}) "
                                              f"for {who}"))
    for i, note in enumerate(m["logs"]):
        name = Path(note["path"]).name
        if note["status"] != "complete" or note["skipped_bytes"]:
            out.append((run, f"log {i + 1}", f"{name}: {note['status']}: {note['detail']}"))
        else:
            out.append((run, f"log {i + 1}", f"{name}: complete, {note['records']} records"))
    for i, r in enumerate(m.get("remarks", [])):
        out.append((run, f"note {i + 1}", r))
    f = m.get("formation")
    if f:
        s = "formation"
        out.append((s, "D optimal, final / mean", f"{_num(f['d_opt_final_m'])} / {_num(f['d_opt_mean_m'], 'm')}"))
        if f.get("d_rank_final_m") is not None:
            out.append((s, "D rank assignment, final", _num(f["d_rank_final_m"], "m")))
            out.append((s, "assignment gap, final / max", f"{_num(f['assignment_gap_final_m'])} / "
                                                          f"{_num(f['assignment_gap_max_m'], 'm')}"))
            out.append((s, "largest target error, final", _num(f["max_target_error_final_m"], "m")))
        if f.get("criterion"):
            out.append((s, "tolerance", f["criterion"]))
            ttf = f.get("time_to_form")
            if mav and ttf is not None:
                formed = _at(m["start_t"] + ttf, tu, base)
                if m.get("handover_t") is not None and m["start_t"] + ttf <= m["handover_t"]:
                    formed += " (already within tolerance at the handover: formed during take-off)"
                out.append((s, "formed at", formed))
                good = f.get("formed_from")
                out.append((s, "formed for good from", "-" if good is None else _at(m["start_t"] + good, tu, base)))
            else:
                out.append((s, "time to form", _num(ttf, tu)))
                out.append((s, "formed for good from", _num(f.get("formed_from"), tu)))
            out.append((s, "share of time within tolerance", _num(f.get("share_within_tolerance"))))
            for r in f.get("reform_after_crash", []):
                out.append((s, f"re-formed after crash of {name_of(r['robot'])}", _num(r["reform_time"], tu)))
    sf = m.get("safety") or {}
    s = "safety"
    ms = sf.get("min_separation")
    if ms:
        out.append((s, "min separation", f"{_num(ms['distance_m'], 'm')} at {_at(ms['t'], tu, base)}, "
                                         f"{'vehicles' if mav else 'robots'} {name_of(ms['robots'][0])} and "
                                         f"{name_of(ms['robots'][1])}"))
    mc = sf.get("min_obstacle_clearance")
    if mc:
        out.append((s, "min obstacle clearance", f"{_num(mc['distance_m'], 'm')} at {_at(mc['t'], tu, base)}, robot "
                                                 f"{mc['robot']}, obstacle {mc['obstacle']}"))
    if "robot_contacts" in sf:
        out.append((s, f"contacts (<= {sf['contact_threshold_m']:g} m)",
                    f"{sf['robot_contacts']} robot-robot, {sf['obstacle_contacts']} robot-obstacle"))
    out.append((s, "collisions reported by the log", str(sf.get("reported_collisions_total", 0))))
    for c in sf.get("reported_collisions", [])[:5]:
        other = c["other"] if c.get("other") is not None else f"obstacle {c['obstacle']}"
        who = f"{c['robot']} and {other}"
        extra = f", impulse {_num(c['impulse'])} N s" if c.get("impulse") is not None else ""
        out.append((s, f"  collision {_at(c['t'], tu, base)}", f"{who}{extra}"))
    for c in sf.get("robot_contact_events", [])[:3]:
        out.append((s, f"  contact {_at(c['t_start'], tu, base)}", f"robots {c['a']} and {c['b']}, "
                                                             f"{_num(c['min_distance_m'], 'm')}"))
    d = m.get("detection")
    if d:
        s = "failure detection"
        out.append((s, "bound (Looks after a crash)", f"{_num(d['bound_activations'])} = threshold "
                                                       f"{_num(d['suspicion_threshold'])} + 1"))
        for c in d["per_crash"]:
            und = f", never by {c['undetected_by']}" if c["undetected_by"] else ""
            after = _num(c["all_correct_detect_after"], tu)
            out.append((s, f"crash of {name_of(c['robot'])}",
                        f"all correct detect after {after}, worst {_num(c['worst_activations'])} Looks{und}"))
        out.append((s, "every detection within bound", _num(d["all_within_bound"])))
        q = d["qos"]
        per = tu or "time unit"
        out.append((s, "false suspicions", f"{d['mistakes_total']} (rate {_num(q['mistake_rate'])} per {per} per pair,"
                                           f" mean T_M {_num(q['mean_mistake_duration'], tu)})"))
        out.append((s, "query accuracy P_A", _num(q["query_accuracy"], digits=6)))
        ag = d["agreement"]
        when = (lambda v: "-" if v is None else _at(v, tu, base)) if mav else (lambda v: _num(v, tu))
        out.append((s, "suspected sets agree from", when(ag["agreed_from"])))
        out.append((s, "...and are exactly the crashed from", when(ag["accurate_from"])))
    a = m.get("agreement")
    if a:
        s = "agreement"
        out.append((s, "believed leaders, max", str(a["leaders_max"])))
        out.append((s, "share of time with one leader", _num(a["one_leader_share"])))
        if "rank_sequences_max" in a:
            out.append((s, "rank sequences, max", str(a["rank_sequences_max"])))
            out.append((s, "share of time with one rank sequence", _num(a["one_rank_sequence_share"])))
            out.append((s, "rank swaps (Lemma 7: none)", str(a["rank_swaps"])))
        if "rank_conflicts_max" in a:
            out.append((s, "robots claiming a taken rank, max", str(a["rank_conflicts_max"])))
        out.append((s, "own-rank changes", str(a["rank_changes"])))
    sc = m.get("schedule")
    if sc:
        s = "scheduler"
        verdict = {True: "ok", False: "EXCEEDED", None: "?"}[sc["k_respected"]]
        out.append((s, "realized k / assumed k", f"{_num(sc['realized_k'])} / {_num(sc['assumed_k'])} ({verdict})"))
        if sc.get("unreported_looks"):
            out.append((s, "Looks no robot reported (no belief logged)", str(sc["unreported_looks"])))
        out.append((s, "activations per correct robot", f"{_num(sc['activations_min_correct'])} .. "
                                                          f"{_num(sc['activations_max'])}"))
        out.append((s, "zero-length moves (correct)", f"{sc['zero_moves_correct']} of {sc['moves']}"))
        out.append((s, "snapshot age at move, mean / max", f"{_num(sc['snapshot_age_mean'])} / "
                                                            f"{_num(sc['snapshot_age_max'], tu or 'time units')}"))
    mo = m.get("motion") or {}
    s = "motion"
    if mo.get("speed_per_robot"):
        fastest = max(mo["speed_per_robot"].items(), key=lambda kv: kv[1]["max"])
        out.append((s, "fastest robot", f"{fastest[0]}: {_num(fastest[1]['max'], 'm/s' if tu else 'm per unit time')}"))
    pa = mo.get("per_activation")
    if pa and pa["activations"]:
        out.append((s, "move per activation, max / mean", f"{_num(pa['speed_max'])} / {_num(pa['speed_mean'], 'm')}"))
        out.append((s, "turn per activation, max", _num(pa["angular_max_rad"], "rad")))
        if pa["speed_over_bound"] is not None:
            out.append((s, "over Theorem 12 bounds (speed, turn)", f"{pa['speed_over_bound']}, "
                                                                   f"{pa['angular_over_bound']}"))
    fl = m.get("flocking")
    if fl:
        s = "flocking"
        out.append((s, "neighbour distance error, final", f"mean {_num(fl['distance_error_mean_final_m'])}, max "
                                                           f"{_num(fl['distance_error_max_final_m'], 'm')}"))
        out.append((s, "deviation energy, final", _num(fl["deviation_energy_final"])))
        out.append((s, "connected groups, final / max", f"{fl['groups_final']} / {fl['groups_max']}"))
        out.append((s, "polarization, final", _num(fl["polarization_final"])))
        out.append((s, "progress along F", _num(fl["progress_final_m"], "m")))
    out.extend(perception_rows(m))
    for i, link in enumerate(m.get("links", [])):
        s = f"link {i + 1}"
        senders = link["senders"]
        out.append((s, "file", Path(link["path"]).name))
        lost = sum(x["lost"] for x in senders)
        out.append((s, "messages", f"{link['messages']} from {len(senders)} senders, {lost} lost (sequence gaps)"))
        out.append((s, "lost per sender", ", ".join(_sender_loss(x) for x in senders)))
        if link.get("signed") is not None:
            out.append((s, "signed / unsigned", f"{link['signed']} / {link['messages'] - link['signed']}"))
        top = ", ".join(f"{k} {v}" for k, v in list(link["by_type"].items())[:4])
        out.append((s, "most frequent", top))
        hb = [x for x in senders if x["heartbeats"] >= 2]
        if hb:
            worst = max(hb, key=lambda x: x["heartbeat_max_gap_s"] / x.get("clock_speedup", 1.0))
            ended = _at(worst["heartbeat_max_gap_at_s"], "s", base)
            speed = worst.get("clock_speedup", 1.0)
            wall = (f"; {_num(worst['heartbeat_max_gap_s'] / speed, 's')} of wall time at {speed:g}x: a ground "
                    "station heartbeats on the wall clock") if speed != 1.0 else ""
            out.append((s, "longest heartbeat gap",
                        f"{_num(worst['heartbeat_max_gap_s'], 's')} (sysid {worst['sysid']}, ended at {ended}{wall})"))
    sec = m.get("link_security")
    if sec:
        causes = ", ".join(f"{k} {v}" for k, v in sec["refused"].items() if v) or "none"
        out.append(("link security", "frames refused", f"{sec['refused_total']} ({causes})"))
        out.append(("link security", "noise, commands denied, control refused",
                    f"{sec['noise_datagrams']} datagrams, {sec['commands_denied']}, "
                    f"{sec['control_requests_refused']} requests"))
    return out


def _sender_loss(x: dict[str, Any]) -> str:
    """One sender's loss on a link, its frames on other links told apart (one sequence counter across them)."""
    text = f"sysid {x['sysid']}:{x['compid']} {x['lost']} of {x['messages'] + x['lost']}"
    if x.get("sent_elsewhere"):
        text += f" (+{x['sent_elsewhere']} gaps that are its frames on its other links: one counter for all)"
    return text


def perception_source(pe: dict[str, Any]) -> str:
    """How agents saw their neighbours, in one line: the source and, for telemetry, the Look trigger and radio."""
    if pe["source"] != "telemetry":
        return pe["source"]
    rng = "all" if pe.get("range_m") is None else _num(pe["range_m"], "m")
    return (f"telemetry (Looks: {pe['look']}; radio {_num(pe['rate_hz'], 'Hz')}, {_num(pe['latency_ms'], 'ms')} "
            f"latency, {_num(100 * pe['loss'])} % loss, range {rng}; silent after {_num(pe['silence_s'], 's')})")


def _spread(x: dict[str, Any], unit: str) -> str:
    return f"{_num(x['median'])} / {_num(x['p99'])} / {_num(x['max'], unit)}"


def perception_rows(m: dict[str, Any]) -> list[Row]:
    """The telemetry section's rows (none for sensor runs)."""
    pe = m.get("perception") or {}
    if pe.get("source") != "telemetry" or not pe.get("looks"):
        return []
    s = "telemetry perception"
    o = pe["looks"]["overall"]
    out = [(s, "Looks (that waited for news)", f"{o['looks']} ({o['looks_waited']})"),
           (s, "Looks with a silent neighbour", str(o["looks_with_silent"])),
           (s, "activations without a look record", str(o.get("looks_unrecorded", "-"))),
           (s, "fix age at a Look, median / p99 / max", _spread(o["fix_age_s"], "s")),
           (s, "wait at a Look, median / p99 / max", _spread(o["wait_s"], "s"))]
    for who, f in pe["looks"]["per_observer"].items():
        out.append((s, f"{who}: Looks, fix age max, wait max",
                    f"{f['looks']}, {_num(f['fix_age_s']['max'], 's')}, {_num(f['wait_s']['max'], 's')}"))
    out.append((s, "false suspicions after stale fixes",
                f"{pe['suspicions_after_stale_fixes']} of {pe['false_suspicions_checked']}"
                + (f" ({pe['suspicions_unknown_fixes']} without fixes to check)" if pe["suspicions_unknown_fixes"]
                   else "")))
    for c in pe["suspicions"][:20]:
        age = _num(c["max_fix_age_s"], "s")
        out.append((s, f"{c['observer']} suspected {c['suspect']} at {_num(c['t_start'], 's')}",
                    f"{'stale' if c['stale'] else 'fresh' if c['stale'] is False else 'unknown'}: "
                    f"fix age up to {age}, {c['silent_looks']} Looks with a silent neighbour"))
    return out


def format_rows(per_run: Sequence[list[Row]], titles: Sequence[str] | None = None, width: int = 60) -> str:
    """One table: the figures down the left, one value column per run."""
    keys: list[tuple[str, str]] = []
    values: list[dict[tuple[str, str], str]] = []
    for rs in per_run:
        dv: dict[tuple[str, str], str] = {}
        for sec, name, val in rs:
            key = (sec, name)
            if key not in keys:
                keys.append(key)
            dv[key] = val
        values.append(dv)
    name_w = max((len(n) for _, n in keys), default=10) + 2
    lines: list[str] = []
    if titles and len(per_run) > 1:
        lines.append(" " * name_w + " | ".join(t[:width].ljust(width) for t in titles))
    order = list(dict.fromkeys(s for s, _ in keys))
    for sec in order:
        lines.append(f"[{sec}]")
        for s, n in keys:
            if s != sec:
                continue
            cells = [dv.get((s, n), "-") for dv in values]
            if len(cells) == 1:
                lines.append(f"  {n.ljust(name_w)}{cells[0]}")
            else:
                lines.append(f"  {n.ljust(name_w)}" + " | ".join(c[:width].ljust(width) for c in cells))
    return "\n".join(lines)
