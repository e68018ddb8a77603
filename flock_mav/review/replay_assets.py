# ruff: noqa: E501  (the embedded script and style sheet keep their own line lengths)
"""The replay's inline script and style sheet (flock_mav/review/replay.py embeds them once per page).

Plain JavaScript and CSS, no library: every `.replay` block of a page is started from its own JSON
data, or, with `data-live`, from a URL it polls (the live view).
"""

import json

VEHICLE_COLORS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#17becf", "#bcbd22",
                  "#7f7f7f", "#393b79", "#637939", "#8c6d31", "#843c39", "#7b4173", "#3182bd", "#e6550d",
                  "#31a354", "#756bb1", "#636363", "#6baed6")
"""Vehicle i's colour (i-th robot of the run, cyclic) in the replay and in the report's trajectory plot; no red,
which marks crashes."""

STYLE = """
.replay { background: #fff; border-radius: 6px; padding: 8px 10px; box-shadow: 0 1px 3px rgba(0,0,0,.08); }
.replay h3 { margin: 0 0 6px 0; font-size: 0.95em; }
.replay-caption { font-weight: normal; color: #6a7482; font-size: 0.9em; margin-left: 0.6em; }
.replay-stage { display: flex; gap: 10px; align-items: flex-start; }
.replay-canvas { border: 1px solid #e1e5ea; border-radius: 4px; background: #fbfcfd; width: 900px; height: 560px;
                 max-width: 100%; }
.replay-side { font-size: 0.8em; color: #3b4656; min-width: 200px; max-width: 320px; }
.replay-legend div { margin: 2px 0; white-space: nowrap; }
.replay-legend i { display: inline-block; width: 14px; text-align: center; margin-right: 6px; font-style: normal; }
.replay-events { list-style: none; padding: 0; margin: 8px 0 0 0; max-height: 380px; overflow-y: auto; }
.replay-events li { cursor: pointer; padding: 1px 4px; border-radius: 3px; }
.replay-events li:hover { background: #eef2f7; }
.replay-events li.past { color: #9aa3ae; }
.replay-controls { display: flex; align-items: center; gap: 10px; margin-top: 6px; font-size: 0.9em; }
.replay-controls button { font: inherit; padding: 2px 10px; border: 1px solid #c5ccd6; border-radius: 4px;
                          background: #f4f6f9; cursor: pointer; }
.replay-slider { flex: 1; }
.replay-time { font-variant-numeric: tabular-nums; min-width: 12em; }
body.replay-page { font-family: system-ui, -apple-system, "Segoe UI", sans-serif; margin: 16px; color: #1d2430;
                   background: #f4f6f9; }
"""

SCRIPT = r"""
(function () {
  'use strict';
  var COLORS = VEHICLE_COLORS_JSON;
  var CRASH = '#d0342c', FALSE_SUSPICION = '#f28e2b', LEADER = '#e0a800';
  var LOST_AFTER = 3;  // live: failed polls in a row (a second apart) before the page says the server is gone

  function niceStep(span) {
    var raw = span / 8, p = Math.pow(10, Math.floor(Math.log10(raw))), m = raw / p;
    return (m < 1.5 ? 1 : m < 3.5 ? 2 : m < 7.5 ? 5 : 10) * p;
  }

  function Replay(root) {
    this.root = root;
    this.canvas = root.querySelector('.replay-canvas');
    this.ctx = this.canvas.getContext('2d');
    this.slider = root.querySelector('.replay-slider');
    this.playBtn = root.querySelector('.replay-play');
    this.speedSel = root.querySelector('.replay-speed');
    this.timeEl = root.querySelector('.replay-time');
    this.stateEl = root.querySelector('.replay-state');
    this.eventsEl = root.querySelector('.replay-events');
    this.d = JSON.parse(root.querySelector('.replay-data').textContent);
    this.frame = 0;
    this.playing = false;
    this.follow = true;
    this.updates = 0;
    this.simT = null;
    var self = this;
    this.playBtn.addEventListener('click', function () { self.setPlaying(!self.playing); });
    root.querySelector('.replay-step').addEventListener('click', function () { self.seekFrame(self.frame + 1); });
    this.slider.addEventListener('input', function () {
      self.follow = +self.slider.value >= self.n() - 1;
      self.seekFrame(+self.slider.value);
    });
    this.prepare();
    this.legend();
    var h = window.location.hash.replace(/^#/, '').split('&'), seek = null, play = false;
    h.forEach(function (kv) {
      var p = kv.split('=');
      if (p[0] === 't' && p.length > 1 && isFinite(+p[1])) { seek = +p[1] + (self.d.t0 || 0); }  // the time shown
      if (p[0] === 'play') { play = true; }
    });
    if (root.dataset.live) {
      this.poll(0);
    } else {
      this.seekFrame(seek === null ? 0 : this.frameAt(seek));
      if (play) { this.setPlaying(true); }
    }
  }

  Replay.prototype.n = function () { return this.d.t.length; };

  Replay.prototype.prepare = function () {
    var d = this.d, self = this;
    this.crashT = {};
    (d.crashes || []).forEach(function (c) {
      if (!(c.robot in self.crashT) || c.t < self.crashT[c.robot]) { self.crashT[c.robot] = c.t; }
    });
    this.col = {};
    d.robots.forEach(function (r, i) { self.col[r] = i; });
    var x0 = Infinity, y0 = Infinity, x1 = -Infinity, y1 = -Infinity, s = d.scale || 100;
    function take(x, y) { if (x < x0) { x0 = x; } if (x > x1) { x1 = x; } if (y < y0) { y0 = y; } if (y > y1) { y1 = y; } }
    d.x.forEach(function (xs, i) {
      var ys = d.y[i];
      for (var k = 0; k < xs.length; k++) { if (xs[k] !== null && ys[k] !== null) { take(xs[k] / s, ys[k] / s); } }
    });
    (d.obstacles || []).forEach(function (o) {
      if (o.kind === 'disc') { take(o.c[0] - o.r, o.c[1] - o.r); take(o.c[0] + o.r, o.c[1] + o.r); }
      else { o.v.forEach(function (v) { take(v[0], v[1]); }); }
    });
    (d.path || []).forEach(function (p) { take(p[0], p[1]); });
    if (!isFinite(x0)) { x0 = -10; y0 = -10; x1 = 10; y1 = 10; }
    var pad = Math.max(2, 0.06 * Math.max(x1 - x0, y1 - y0));
    this.box = [x0 - pad, y0 - pad, x1 + pad, y1 + pad];
    var span = d.t.length > 1 ? d.t[d.t.length - 1] - d.t[0] : 1;
    this.trailT = Math.max(5, Math.min(30, span / 10));
    this.events = (d.events || []).slice();
    Object.keys(this.crashT).forEach(function (r) {
      var label = d.labels[self.col[r]] || ('robot ' + r);
      self.events.push({t: self.crashT[r], kind: 'crash', label: 'crash of ' + label});
    });
    this.events.sort(function (a, b) { return a.t - b.t; });
    this.eventsEl.innerHTML = '';
    this.events.forEach(function (e) {
      var li = document.createElement('li');
      li.textContent = self.fmt(e.t) + '  ' + e.label;
      li.dataset.t = e.t;
      li.addEventListener('click', function () { self.follow = false; self.seekFrame(self.frameAt(e.t)); });
      self.eventsEl.appendChild(li);
    });
    this.slider.max = Math.max(0, this.n() - 1);
  };

  Replay.prototype.legend = function () {
    var who = this.d.time_unit === 's' ? 'vehicle' : 'robot';
    var d = this.d, live = !!this.root.dataset.live;  // only what this run has (live: what it may get)
    var rows = [['&#9679;', '#1f77b4', who + ' (trail: last ' + Math.round(this.trailT) + (this.unit() || ' time units') + ')'],
                ['&#10005;', CRASH, 'crashed']];
    if (live || (d.leader || []).length) { rows.push(['&#9711;', LEADER, 'believed leader']); }
    if (d.targets) { rows.push(['&#9633;', '#555', 'formation target']); }
    if ((d.suspicions || []).length) {
      rows.push(['&#8212;', CRASH, 'suspects a crashed ' + who], ['&#8212;', FALSE_SUSPICION, 'false suspicion']);
    }
    if (live) { rows.push(['', FALSE_SUSPICION, 'suspects N: how many the agent suspects']); }
    if (this.d.range_m) { rows.push(['&#9711;', '#9aa3ae', 'sensing range ' + this.d.range_m + ' m']); }
    if ((this.d.obstacles || []).length) { rows.push(['&#9632;', '#9aa3ae', 'obstacle']); }
    if ((this.d.path || []).length) { rows.push(['&#8943;', '#666', 'leader path']); }
    this.root.querySelector('.replay-legend').innerHTML = rows.map(function (r) {
      return '<div><i style="color:' + r[1] + '">' + r[0] + '</i>' + r[2] + '</div>';
    }).join('');
  };

  Replay.prototype.unit = function () { return this.d.time_unit === 's' ? ' s' : ''; };
  Replay.prototype.fmt = function (t) { return (Math.round((t - (this.d.t0 || 0)) * 10) / 10).toFixed(1) + this.unit(); };
  Replay.prototype.tname = function () { return this.d.time_base === 'mission' ? 'mission t = ' : 't = '; };

  Replay.prototype.frameAt = function (t) {
    var ts = this.d.t, lo = 0, hi = ts.length - 1;
    if (hi < 0) { return 0; }
    while (lo < hi) { var mid = (lo + hi + 1) >> 1; if (ts[mid] <= t) { lo = mid; } else { hi = mid - 1; } }
    return lo;
  };

  Replay.prototype.setPlaying = function (on) {
    var self = this;
    this.playing = on && this.n() > 1;
    this.playBtn.innerHTML = this.playing ? '&#10074;&#10074; pause' : '&#9654; play';
    if (!this.playing) { return; }
    if (this.frame >= this.n() - 1) { this.frame = 0; }
    this.simT = this.d.t[this.frame];
    var last = null;
    function tick() {  // timers, not animation frames: they run in hidden tabs and under virtual time too
      if (!self.playing) { return; }
      var now = window.performance.now();
      if (last !== null) {
        self.simT += (now - last) / 1000 * (+self.speedSel.value || 1);
        var f = self.frameAt(self.simT);
        if (f >= self.n() - 1 && !self.root.dataset.live) { self.setPlaying(false); self.draw(self.n() - 1); return; }
        if (f !== self.frame) { self.draw(f); }
      }
      last = now;
      window.setTimeout(tick, 40);
    }
    tick();
  };

  Replay.prototype.seekFrame = function (f) {
    f = Math.max(0, Math.min(this.n() - 1, f));
    this.simT = this.d.t[f];
    this.draw(f);
  };

  Replay.prototype.pos = function (i, f) {
    var s = this.d.scale || 100, x = this.d.x[i][f], y = this.d.y[i][f];
    return (x === null || y === null || x === undefined) ? null : [x / s, y / s];
  };

  Replay.prototype.leaderAt = function (t) {
    var l = this.d.leader || [], who = null;
    for (var k = 0; k < l.length && l[k][0] <= t; k++) { who = l[k][1]; }
    return who;
  };

  Replay.prototype.draw = function (f) {
    var d = this.d, ctx = this.ctx, self = this;
    if (!this.n()) { return; }
    this.frame = f;
    var dpr = window.devicePixelRatio || 1, W = this.canvas.clientWidth || 900, H = this.canvas.clientHeight || 560;
    if (this.canvas.width !== Math.round(W * dpr)) { this.canvas.width = Math.round(W * dpr); this.canvas.height = Math.round(H * dpr); }
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    var b = this.box, m = 34, sc = Math.min((W - 2 * m) / (b[2] - b[0]), (H - 2 * m) / (b[3] - b[1]));
    var ox = (W - sc * (b[2] - b[0])) / 2, oy = (H - sc * (b[3] - b[1])) / 2;
    function px(p) { return [ox + (p[0] - b[0]) * sc, H - oy - (p[1] - b[1]) * sc]; }
    ctx.clearRect(0, 0, W, H);
    // grid, metres
    var step = niceStep(Math.max(b[2] - b[0], b[3] - b[1]));
    ctx.strokeStyle = '#eef1f4'; ctx.fillStyle = '#98a1ad'; ctx.lineWidth = 1; ctx.font = '10px sans-serif';
    for (var gx = Math.ceil(b[0] / step) * step; gx <= b[2]; gx += step) {
      var a = px([gx, b[1]]); ctx.beginPath(); ctx.moveTo(a[0], 0); ctx.lineTo(a[0], H); ctx.stroke();
      ctx.fillText(+gx.toFixed(6) + ' m', a[0] + 2, H - 4);
    }
    for (var gy = Math.ceil(b[1] / step) * step; gy <= b[3]; gy += step) {
      var c = px([b[0], gy]); ctx.beginPath(); ctx.moveTo(0, c[1]); ctx.lineTo(W, c[1]); ctx.stroke();
      ctx.fillText(+gy.toFixed(6) + ' m', 3, c[1] - 2);
    }
    // obstacles, path
    ctx.fillStyle = 'rgba(120,130,145,0.35)'; ctx.strokeStyle = '#7d8794';
    (d.obstacles || []).forEach(function (o) {
      ctx.beginPath();
      if (o.kind === 'disc') { var cc = px(o.c); ctx.arc(cc[0], cc[1], o.r * sc, 0, 2 * Math.PI); }
      else { o.v.forEach(function (v, k) { var q = px(v); if (k) { ctx.lineTo(q[0], q[1]); } else { ctx.moveTo(q[0], q[1]); } }); ctx.closePath(); }
      ctx.fill(); ctx.stroke();
    });
    if ((d.path || []).length) {
      ctx.setLineDash([3, 4]); ctx.strokeStyle = '#666'; ctx.beginPath();
      d.path.forEach(function (p, k) { var q = px(p); if (k) { ctx.lineTo(q[0], q[1]); } else { ctx.moveTo(q[0], q[1]); } });
      ctx.stroke(); ctx.setLineDash([]);
    }
    var t = d.t[f], n = d.robots.length, here = [], crashed = [];
    for (var i = 0; i < n; i++) {
      here.push(this.pos(i, f));
      var r = d.robots[i];
      crashed.push(r in this.crashT && this.crashT[r] <= t);
    }
    // sensing range
    if (d.range_m) {
      ctx.strokeStyle = 'rgba(110,120,135,0.18)';
      here.forEach(function (p, k) { if (p && !crashed[k]) { var q = px(p); ctx.beginPath(); ctx.arc(q[0], q[1], d.range_m * sc, 0, 2 * Math.PI); ctx.stroke(); } });
    }
    // trails
    var f0 = this.frameAt(t - this.trailT);
    for (i = 0; i < n; i++) {
      ctx.strokeStyle = COLORS[i % COLORS.length]; ctx.globalAlpha = 0.55; ctx.lineWidth = 1.5; ctx.beginPath();
      var started = false;
      for (var k = f0; k <= f; k++) {
        var p = this.pos(i, k);
        if (!p) { started = false; continue; }
        var q = px(p);
        if (started) { ctx.lineTo(q[0], q[1]); } else { ctx.moveTo(q[0], q[1]); started = true; }
      }
      ctx.stroke(); ctx.globalAlpha = 1;
    }
    // formation targets
    if (d.targets) {
      for (i = 0; i < n; i++) {
        var tx = d.targets.x[i][f], ty = d.targets.y[i][f];
        if (tx === null || ty === null || tx === undefined || crashed[i]) { continue; }
        var tq = px([tx / (d.scale || 100), ty / (d.scale || 100)]);
        ctx.strokeStyle = COLORS[i % COLORS.length]; ctx.lineWidth = 1.2;
        ctx.strokeRect(tq[0] - 4, tq[1] - 4, 8, 8);
        if (here[i]) { var hq = px(here[i]); ctx.globalAlpha = 0.35; ctx.beginPath(); ctx.moveTo(hq[0], hq[1]); ctx.lineTo(tq[0], tq[1]); ctx.stroke(); ctx.globalAlpha = 1; }
      }
    }
    // suspicions: observer -> suspect
    var suspects = {}, suspectedBy = {}, drawnSusp = 0, falseSusp = 0;
    (d.suspicions || []).forEach(function (s) {
      var p = s[0], q = s[1];
      if (!(s[2] <= t && t < s[3])) { return; }
      var ip = self.col[p], iq = self.col[q];
      if (ip === undefined || iq === undefined || crashed[ip] || !here[ip] || !here[iq]) { return; }
      var real = crashed[iq], a = px(here[ip]), bq = px(here[iq]);
      ctx.strokeStyle = real ? 'rgba(208,52,44,0.45)' : FALSE_SUSPICION; ctx.lineWidth = real ? 1 : 2;
      ctx.setLineDash(real ? [] : [5, 3]);
      ctx.beginPath(); ctx.moveTo(a[0], a[1]); ctx.lineTo(bq[0], bq[1]); ctx.stroke(); ctx.setLineDash([]);
      (suspects[p] = suspects[p] || []).push(q); (suspectedBy[q] = suspectedBy[q] || []).push(p);
      drawnSusp++; if (!real) { falseSusp++; }
    });
    // vehicles
    var leader = this.leaderAt(t), vehicles = [], rect = this.canvas.getBoundingClientRect();
    for (i = 0; i < n; i++) {
      var rr = d.robots[i], pp = here[i];
      var styleName = crashed[i] ? 'crashed' : (rr === leader ? 'leader' : 'flying');
      var info = {robot: rr, label: d.labels[i], style: styleName, suspected_by: suspectedBy[rr] || [], suspects: suspects[rr] || []};
      if (pp) {
        var v = px(pp);
        info.x_m = pp[0]; info.y_m = pp[1]; info.px = Math.round(v[0]); info.py = Math.round(v[1]);
        info.page_x = Math.round(rect.left + window.scrollX + v[0]); info.page_y = Math.round(rect.top + window.scrollY + v[1]);
        if (crashed[i]) {
          ctx.strokeStyle = CRASH; ctx.lineWidth = 3.5; ctx.beginPath();
          ctx.moveTo(v[0] - 7, v[1] - 7); ctx.lineTo(v[0] + 7, v[1] + 7); ctx.moveTo(v[0] + 7, v[1] - 7); ctx.lineTo(v[0] - 7, v[1] + 7); ctx.stroke();
        } else {
          if (styleName === 'leader') { ctx.strokeStyle = LEADER; ctx.lineWidth = 3; ctx.beginPath(); ctx.arc(v[0], v[1], 10, 0, 2 * Math.PI); ctx.stroke(); }
          ctx.fillStyle = COLORS[i % COLORS.length]; ctx.beginPath(); ctx.arc(v[0], v[1], 5.5, 0, 2 * Math.PI); ctx.fill();
          ctx.strokeStyle = '#fff'; ctx.lineWidth = 1; ctx.stroke();
        }
        ctx.fillStyle = crashed[i] ? CRASH : '#1d2430'; ctx.font = '11px sans-serif';
        var sysid = /sysid (\d+)/.exec(d.labels[i] || '');  // a vehicle is named by its system id, as ground stations do
        info.tag = sysid ? sysid[1] : String(rr);
        ctx.fillText(info.tag, v[0] + 9, v[1] - 7);
        var count = d.suspected ? d.suspected[i] : null;  // live: how many the agent suspects (its status line)
        if (count && !crashed[i]) {
          ctx.fillStyle = FALSE_SUSPICION; ctx.font = 'bold 10px sans-serif'; ctx.fillText('suspects ' + count, v[0] + 9, v[1] + 12);
        }
        if (d.suspected) { info.suspects_count = d.suspected[i]; }
      }
      vehicles.push(info);
    }
    // collisions within half a second
    (d.collisions || []).forEach(function (c) {
      if (Math.abs(c.t - t) > 0.5) { return; }
      var ic = self.col[c.robot]; if (ic === undefined || !here[ic]) { return; }
      var q = px(here[ic]); ctx.fillStyle = '#000'; ctx.font = '16px sans-serif'; ctx.fillText('\u2605', q[0] - 6, q[1] + 6);
    });
    ctx.fillStyle = '#1d2430'; ctx.font = 'bold 13px sans-serif';
    ctx.fillText(this.tname() + this.fmt(t), 10, 18);
    this.slider.max = Math.max(0, this.n() - 1);
    this.slider.value = f;
    this.timeEl.textContent = this.tname() + this.fmt(t) + ' / ' + this.fmt(d.t[d.t.length - 1]);
    Array.prototype.forEach.call(this.eventsEl.children, function (li) { li.classList.toggle('past', +li.dataset.t <= t); });
    var crashedIds = vehicles.filter(function (v) { return v.style === 'crashed'; }).map(function (v) { return v.robot; });
    if (!this.root.dataset.firstDrawMs) { this.root.dataset.firstDrawMs = Math.round(window.performance.now()); }
    this.root.dataset.t = t;
    this.root.dataset.frame = f;
    this.root.dataset.crashed = crashedIds.join(',');
    this.stateEl.textContent = JSON.stringify({t: t, t_shown: t - (d.t0 || 0), time_base: d.time_base || 'log',
      frame: f, frames: this.n(), t_first: d.t[0],
      t_last: d.t[d.t.length - 1], updates: this.updates, playing: this.playing, leader: leader,
      suspicions_drawn: drawnSusp, false_suspicions_drawn: falseSusp, crashed: crashedIds, vehicles: vehicles,
      done: !!this.done});
  };

  // live: append frames from the server as the mission flies (long polling)
  Replay.prototype.poll = function (since) {
    var self = this, url = this.root.dataset.live + (this.root.dataset.live.indexOf('?') < 0 ? '?' : '&') + 'since=' + since;
    fetch(url, {cache: 'no-store'}).then(function (r) { return r.json(); }).then(function (u) {
      var d = self.d, grew = (u.t || []).length > 0;
      if (u.meta) { Object.keys(u.meta).forEach(function (k) { d[k] = u.meta[k]; }); if (!d.x.length) { d.x = d.robots.map(function () { return []; }); d.y = d.robots.map(function () { return []; }); } }
      (u.t || []).forEach(function (t) { d.t.push(t); });
      (u.x || []).forEach(function (xs, i) { Array.prototype.push.apply(d.x[i], xs); Array.prototype.push.apply(d.y[i], u.y[i]); });
      ['crashes', 'leader', 'suspicions', 'events', 'collisions', 'suspected'].forEach(function (k) { if (u[k]) { d[k] = u[k]; } });
      self.done = !!u.done;
      if (grew) { self.updates++; }
      if (grew || u.meta) { self.prepare(); self.legend(); }
      if (self.n()) { self.draw(self.follow ? self.n() - 1 : self.frame); }
      else { self.timeEl.textContent = u.done ? 'the run ended before the handover' : 'waiting for the handover ...'; }
      if (u.done) { self.timeEl.textContent += '  (run over)'; }
      self.failures = 0;
      if (!u.done) { self.poll(u.next); }
    }).catch(function () {  // the server went away (the runner was stopped or killed): say so, stop asking
      self.failures = (self.failures || 0) + 1;
      if (self.failures < LOST_AFTER) { window.setTimeout(function () { self.poll(since); }, 1000); return; }
      if (self.n()) { self.draw(self.frame); }
      self.root.dataset.lost = 'true';
      self.timeEl.textContent += '  (the live view stopped answering: the run is over or was stopped)';
    });
  };

  function start() {
    document.querySelectorAll('.replay').forEach(function (root) {
      try { root.replay = new Replay(root); } catch (e) {
        var s = root.querySelector('.replay-state'); if (s) { s.textContent = JSON.stringify({error: String(e)}); }
      }
    });
  }
  if (document.readyState === 'loading') { document.addEventListener('DOMContentLoaded', start); } else { start(); }
})();
""".replace("VEHICLE_COLORS_JSON", json.dumps(list(VEHICLE_COLORS)))
