// trailersim studio: the page. It holds the tab's scenario (the fields of a scenario file, as
// JSON data), draws it with plotly.js, and on every edit (debounced) sends the whole scenario to
// the server, which checks and runs it; only the answer to the newest edit is drawn. Nothing
// received is evaluated: text goes into the page as text (textContent), numbers as numbers.
"use strict";

const DEBOUNCE_MS = 150;
const HIT_PX = 10;
const BODY_COLOURS = ["#1f77b4", "#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#17becf",
                      "#bcbd22", "#7f7f7f"];
const KIND_FILL = {wall: "rgba(90,90,90,0.55)", rack: "rgba(176,112,48,0.55)",
                   keep_out: "rgba(214,39,40,0.18)"};

const S = {
  session: null, name: "scenario.toml", initial: null, scenario: null, info: {},
  generation: 0,      // the newest edit sent
  shown: 0,           // the edit whose answer is drawn
  editAt: 0,          // performance.now() of the newest edit
  sentAt: {},         // generation -> performance.now() of the edit it carries
  timer: null, pending: false, answered: 0, result: null, resultScenario: null, error: null, frame: 0,
  latencies: [],      // [generation, ms from the edit to the redrawn envelope]
  drag: null, mode: "drag", revision: 1, busy: 0, planning: false,
};

const $ = (id) => document.getElementById(id);
const gd = () => $("plot");
const clone = (x) => JSON.parse(JSON.stringify(x));
// plotly reads a few HTML tags in its labels: names from a file are shown as text, never as tags
const esc = (x) => String(x).replace(/&/g, "&amp;").replace(/</g, "&lt;").replace(/>/g, "&gt;");

function fmt(v, digits = 4) {
  if (typeof v === "number") {
    if (!Number.isFinite(v)) return String(v);
    if (v !== 0 && Math.abs(v) < 1e-3) return v.toExponential(2);
    return String(Number(v.toPrecision(digits)));
  }
  return v === null || v === undefined ? "—" : String(v);
}

// ----------------------------------------------------------------------------------------------
// talking to the server

async function post(url, body, raw = false) {
  const init = raw
    ? {method: "POST", headers: {"Content-Type": "application/octet-stream"}, body}
    : {method: "POST", headers: {"Content-Type": "application/json"}, body: JSON.stringify(body)};
  let response;
  try {
    response = await fetch(url, init);
  } catch (e) {
    return {error: [`the studio's server does not answer (${e.message}); is it still running?`]};
  }
  let doc;
  try {
    doc = await response.json();
  } catch (e) {
    return {error: [`the server answered ${response.status} without a readable body`]};
  }
  return doc;
}

async function newSession() {
  const doc = await post("/api/session", {});
  if (doc.error) throw new Error(doc.error.join(" "));
  S.session = doc.session;
  return doc;
}

async function call(url, body) {
  let doc = await post(url, {...body, session: S.session});
  if (doc.expired) {  // the server dropped this tab's session (too many tabs): take a new one
    await newSession();
    doc = await post(url, {...body, session: S.session});
  }
  return doc;
}

// ----------------------------------------------------------------------------------------------
// edits

// A committed edit (a typed value, a click, the end of a drag) is sent at once; the positions of
// a drag in progress are debounced, so a fast drag runs the last position, not every move.
function edit(now = true) {
  S.editAt = performance.now();
  drawScene();
  renderPanel();
  clearTimeout(S.timer);
  S.pending = true;
  S.timer = setTimeout(send, now ? 0 : DEBOUNCE_MS);
}

async function send() {
  S.pending = false;
  const generation = ++S.generation;
  S.sentAt[generation] = S.editAt;
  const scenario = clone(S.scenario);
  setBusy(+1);
  const doc = await call("/api/run", {generation, name: S.name, scenario});
  setBusy(-1);
  if (doc.generation !== undefined && doc.generation !== S.generation) return;  // stale
  if (doc.superseded) return;
  S.answered = generation;
  if (doc.error) {
    showError(doc.error);
    $("status").textContent = "error";
    $("status").dataset.status = "error";
    $("status").dataset.generation = String(generation);
    return;
  }
  showError(null);
  S.result = doc.result;
  S.resultScenario = scenario;
  S.shown = generation;
  await drawScene();
  const ms = performance.now() - S.sentAt[generation];
  S.latencies.push([generation, ms]);
  if (S.latencies.length > 1000) S.latencies.shift();
  delete S.sentAt[generation];
  renderResult(ms);
}

function setBusy(delta) {
  S.busy += delta;
  $("status").dataset.busy = S.busy > 0 ? "1" : "0";
}

function showError(lines) {
  const box = $("error");
  if (!lines || !lines.length) {
    box.hidden = true;
    box.textContent = "";
    return;
  }
  box.hidden = false;
  box.textContent = lines.join("\n");
}

// ----------------------------------------------------------------------------------------------
// the scenario's parts

function pathPoints() {
  const p = S.scenario.path;
  return p && (p.kind === "waypoints" || p.kind === "route") && Array.isArray(p.points)
    ? p.points : null;
}

function obstacles() {
  const site = S.scenario.site;
  return site && Array.isArray(site.obstacles) ? site.obstacles : [];
}

function ensureSite() {
  if (!S.scenario.site || typeof S.scenario.site !== "object") {
    S.scenario.site = {margin: 0.0, obstacles: []};
  }
  if (!Array.isArray(S.scenario.site.obstacles)) S.scenario.site.obstacles = [];
  return S.scenario.site;
}

function insertPoint(i, xy) {  // a waypoint before index i (a leg split in two)
  const p = S.scenario.path;
  p.points.splice(i, 0, xy);
  if (Array.isArray(p.directions)) p.directions.splice(Math.max(i - 1, 0), 0,
                                                       p.directions[Math.max(i - 1, 0)] || "forward");
}

function removePoint(i) {
  const p = S.scenario.path;
  if (p.points.length <= 2) return false;
  p.points.splice(i, 1);
  if (Array.isArray(p.directions)) p.directions.splice(Math.min(i, p.directions.length - 1), 1);
  return true;
}

// ----------------------------------------------------------------------------------------------
// pixels and metres

function plotArea() {
  const drag = gd().querySelector(".nsewdrag");
  return drag ? drag.getBoundingClientRect() : null;
}

function ranges() {
  const fl = gd()._fullLayout;
  return fl && fl.xaxis && fl.yaxis ? [fl.xaxis.range, fl.yaxis.range] : null;
}

function toPixel(x, y) {
  const r = plotArea(), rg = ranges();
  if (!r || !rg) return null;
  const [xr, yr] = rg;
  return [r.left + (x - xr[0]) / (xr[1] - xr[0]) * r.width,
          r.top + (yr[1] - y) / (yr[1] - yr[0]) * r.height];
}

function toData(px, py) {
  const r = plotArea(), rg = ranges();
  if (!r || !rg) return null;
  if (px < r.left || px > r.right || py < r.top || py > r.bottom) return null;
  const [xr, yr] = rg;
  return [xr[0] + (px - r.left) / r.width * (xr[1] - xr[0]),
          yr[1] - (py - r.top) / r.height * (yr[1] - yr[0])];
}

const round = (v) => Math.round(v * 1e4) / 1e4;  // 0.1 mm: the handles' resolution

function handles() {  // every draggable point: waypoints first, then the site's corners
  const out = [];
  const pts = pathPoints();
  if (pts) pts.forEach((p, i) => out.push({kind: "point", i, xy: p}));
  obstacles().forEach((o, i) => (o.polygon || []).forEach((p, j) =>
    out.push({kind: "vertex", i, j, xy: p})));
  return out;
}

function nearestHandle(px, py) {
  let best = null, bestD = HIT_PX;
  for (const h of handles()) {
    const q = toPixel(h.xy[0], h.xy[1]);
    if (!q) continue;
    const d = Math.hypot(q[0] - px, q[1] - py);
    if (d < bestD || (d === bestD && best && best.kind !== "point" && h.kind === "point")) {
      best = h; bestD = d;
    }
  }
  return best;
}

function segmentDistance(p, a, b) {
  const dx = b[0] - a[0], dy = b[1] - a[1];
  const L = dx * dx + dy * dy;
  const t = L > 0 ? Math.max(0, Math.min(1, ((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / L)) : 0;
  return Math.hypot(p[0] - a[0] - t * dx, p[1] - a[1] - t * dy);
}

function onDown(ev) {
  if (ev.button !== 0 || !S.scenario) return;
  const xy = toData(ev.clientX, ev.clientY);
  if (!xy) return;
  const mode = S.mode;
  if (mode === "drag") {
    const h = nearestHandle(ev.clientX, ev.clientY);
    if (!h) return;  // plotly pans
    S.drag = h;
    window.addEventListener("mousemove", onMove, true);
    window.addEventListener("mouseup", onUp, true);
  } else if (mode === "add-point") {
    const pts = pathPoints();
    if (!pts) return;
    let best = 1, bestD = Infinity;
    for (let i = 1; i < pts.length; i++) {
      const d = segmentDistance(xy, pts[i - 1], pts[i]);
      if (d < bestD) { bestD = d; best = i; }
    }
    insertPoint(best, [round(xy[0]), round(xy[1])]);
    edit();
  } else if (mode === "add-vertex") {
    let best = null, bestD = Infinity;
    obstacles().forEach((o, i) => {
      const ring = o.polygon;
      for (let j = 0; j < ring.length; j++) {
        const d = segmentDistance(xy, ring[j], ring[(j + 1) % ring.length]);
        if (d < bestD) { bestD = d; best = [i, j + 1]; }
      }
    });
    if (!best) return;
    obstacles()[best[0]].polygon.splice(best[1], 0, [round(xy[0]), round(xy[1])]);
    edit();
  } else if (mode === "delete") {
    const h = nearestHandle(ev.clientX, ev.clientY);
    if (!h) return;
    if (h.kind === "point") {
      if (!removePoint(h.i)) return showError(["a route needs at least 2 points"]);
    } else {
      const ring = obstacles()[h.i].polygon;
      if (ring.length <= 3) obstacles().splice(h.i, 1);  // a triangle's corner: the obstacle
      else ring.splice(h.j, 1);
    }
    edit();
  } else if (mode === "goal") {
    $("goal-x").value = round(xy[0]);
    $("goal-y").value = round(xy[1]);
    drawScene();
  }
  ev.stopPropagation();
  ev.preventDefault();
}

function onMove(ev) {
  if (!S.drag) return;
  const r = plotArea(), rg = ranges();
  if (!r || !rg) return;
  const [xr, yr] = rg;
  const px = Math.min(Math.max(ev.clientX, r.left), r.right);
  const py = Math.min(Math.max(ev.clientY, r.top), r.bottom);
  const x = round(xr[0] + (px - r.left) / r.width * (xr[1] - xr[0]));
  const y = round(yr[1] - (py - r.top) / r.height * (yr[1] - yr[0]));
  const h = S.drag;
  const target = h.kind === "point" ? pathPoints()[h.i] : obstacles()[h.i].polygon[h.j];
  if (target[0] === x && target[1] === y) return;
  target[0] = x;
  target[1] = y;
  ev.stopPropagation();
  ev.preventDefault();
  edit(false);
}

function onUp(ev) {
  window.removeEventListener("mousemove", onMove, true);
  window.removeEventListener("mouseup", onUp, true);
  if (S.drag) {
    S.drag = null;
    if (S.pending) {  // the drag's last position: no need to wait for the debounce
      clearTimeout(S.timer);
      S.timer = setTimeout(send, 0);
    }
    ev.stopPropagation();
    ev.preventDefault();
  }
}

// ----------------------------------------------------------------------------------------------
// drawing

function ringPath(ring) {
  return ring.length ? "M" + ring.map((p) => `${p[0]},${p[1]}`).join("L") + "Z" : "";
}

function polygonShape(rings, fill, line, name) {
  return {type: "path", path: rings.map(ringPath).join(""), fillcolor: fill, fillrule: "evenodd",
          line: {color: line, width: 1}, layer: "below", xref: "x", yref: "y", name};
}

function closed(corners) {  // outlines (k, 2) -> one line with gaps
  const x = [], y = [];
  for (const c of corners) {
    for (const p of c) { x.push(p[0]); y.push(p[1]); }
    x.push(c[0][0], null); y.push(c[0][1], null);
  }
  return [x, y];
}

function bodiesAt(k) {
  const f = S.result && S.result.frames;
  if (!f) return [[], []];
  k = Math.min(Math.max(k, 0), f.t.length - 1);
  return closed(Object.values(f.outlines).map((frames) => frames[k]));
}

function xy(points) {
  return [points.map((p) => (p ? p[0] : null)), points.map((p) => (p ? p[1] : null))];
}

function drawScene() {
  if (!S.scenario) return Promise.resolve();
  const shapes = [], traces = [];
  const r = S.result;
  obstacles().forEach((o) => {
    if (Array.isArray(o.polygon)) {
      shapes.push(polygonShape([o.polygon, ...(o.holes || [])],
                               KIND_FILL[o.kind] || KIND_FILL.keep_out, "#333", o.name));
    }
  });
  if (r) {
    let c = 0;
    for (const [name, polys] of Object.entries(r.envelopes || {})) {
      const colour = name === "wheels" ? "#555555" : BODY_COLOURS[c++ % BODY_COLOURS.length];
      for (const rings of polys) {
        shapes.push({...polygonShape(rings, colour, colour, name), opacity: 0.28});
      }
    }
    for (const conflict of r.conflicts || []) {
      for (const rings of conflict.polygons) {
        shapes.push({...polygonShape(rings, "rgba(220,0,0,0.75)", "#d00000", "conflict"),
                     layer: "above"});
      }
    }
    const route = xy(r.route);
    traces.push({x: route[0], y: route[1], mode: "lines", name: "route (reference of P)",
                 line: {color: "#222", width: 1, dash: "dash"}, hoverinfo: "skip"});
    const trail = xy(r.trail), ktrail = xy(r.trailer_trail);
    traces.push({x: trail[0], y: trail[1], mode: "lines", name: "P", line: {color: "#d62728",
                 width: 1.2}, hoverinfo: "skip"});
    traces.push({x: ktrail[0], y: ktrail[1], mode: "lines", name: "K (last cart)",
                 line: {color: "#111", width: 1.2}, hoverinfo: "skip"});
    if (r.conflicts && r.conflicts.length) {
      traces.push({x: r.conflicts.map((c) => c.x_m), y: r.conflicts.map((c) => c.y_m),
                   mode: "markers", name: "conflict", marker: {symbol: "x", size: 11,
                   color: "#d00000"}, text: r.conflicts.map((c) => esc(`${c.outline} × ${c.obstacle}`)),
                   hoverinfo: "text"});
    }
    const cl = r.clearance;
    if (cl) {
      traces.push({x: [cl.vehicle_point[0], cl.site_point[0]],
                   y: [cl.vehicle_point[1], cl.site_point[1]], mode: "lines+markers",
                   name: "smallest clearance", line: {color: "#ff7f0e", width: 2},
                   marker: {size: 6, color: "#ff7f0e"},
                   text: [`${fmt(cl.value_m * 100, 3)} cm at t = ${fmt(cl.t_s)} s`, esc(cl.obstacle)],
                   hoverinfo: "text"});
    }
    const bodies = bodiesAt(S.frame);
    traces.push({x: bodies[0], y: bodies[1], mode: "lines", name: "bodies at the slider's time",
                 fill: "toself", fillcolor: "rgba(31,119,180,0.35)", line: {color: "#0b3d91",
                 width: 1}, hoverinfo: "skip", uid: "bodies"});
  }
  const pts = pathPoints();
  if (pts) {
    const p = xy(pts);
    traces.push({x: p[0], y: p[1], mode: "lines+markers", name: "waypoints",
                 line: {color: "#1f77b4", width: 1, dash: "dot"},
                 marker: {size: 11, color: "#1f77b4", line: {color: "white", width: 1.5}},
                 text: pts.map((q, i) => `waypoint ${i}`), hoverinfo: "text+x+y"});
  }
  const corners = [[], [], []];
  obstacles().forEach((o) => (o.polygon || []).forEach((q, j) => {
    corners[0].push(q[0]); corners[1].push(q[1]); corners[2].push(esc(`${o.name}, corner ${j}`));
  }));
  if (corners[0].length) {
    traces.push({x: corners[0], y: corners[1], mode: "markers", name: "site corners",
                 marker: {size: 8, symbol: "square", color: "#111"}, text: corners[2],
                 hoverinfo: "text+x+y"});
  }
  const gx = parseFloat($("goal-x").value), gy = parseFloat($("goal-y").value);
  if (Number.isFinite(gx) && Number.isFinite(gy)) {
    const a = (parseFloat($("goal-phi").value) || 0) * Math.PI / 180;
    traces.push({x: [gx, gx + 0.15 * Math.cos(a)], y: [gy, gy + 0.15 * Math.sin(a)],
                 mode: "lines+markers", name: "goal", line: {color: "#e6a100", width: 3},
                 marker: {size: [12, 4], symbol: "star", color: "#e6a100"}, hoverinfo: "x+y"});
  }
  const layout = {
    uirevision: S.revision, dragmode: "pan", hovermode: "closest", showlegend: true,
    legend: {orientation: "h", x: 0, y: 1, yanchor: "bottom"}, margin: {l: 55, r: 15, t: 40, b: 45},
    xaxis: {title: {text: "x [m]"}, zeroline: false, scaleanchor: "y", scaleratio: 1},
    yaxis: {title: {text: "y [m]"}, zeroline: false}, shapes, plot_bgcolor: "white",
  };
  return Plotly.react(gd(), traces, layout, {scrollZoom: true, displaylogo: false,
                                             responsive: true, doubleClick: "reset"});
}

function drawBodies() {
  const i = gd().data ? gd().data.findIndex((t) => t.uid === "bodies") : -1;
  if (i < 0) return;
  const b = bodiesAt(S.frame);
  Plotly.restyle(gd(), {x: [b[0]], y: [b[1]]}, [i]);
}

// ----------------------------------------------------------------------------------------------
// the panel

function el(tag, props = {}, children = []) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(props)) {
    if (k === "text") e.textContent = v;
    else if (k === "data") Object.assign(e.dataset, v);
    else if (k.startsWith("on")) e.addEventListener(k.slice(2), v);
    else e[k] = v;
  }
  for (const c of children) e.append(c);
  return e;
}

function numberInput(value, onchange, step = "0.01") {
  return el("input", {type: "number", step, value: value === undefined ? "" : String(value),
                      onchange: (ev) => {
                        const v = parseFloat(ev.target.value);
                        if (Number.isFinite(v)) onchange(v);
                      }});
}

function renderResult(ms) {
  const r = S.result;
  $("status").textContent = r.status;
  $("status").dataset.status = r.status;
  $("status").dataset.generation = String(S.shown);
  const cl = r.clearance;
  const c = $("clearance");
  if (cl) {
    c.textContent = `${fmt(cl.value_m * 100, 3)} cm at t = ${fmt(cl.t_s)} s (${cl.outline} – ` +
      `${cl.obstacle}, x = ${fmt(cl.vehicle_point[0])}, y = ${fmt(cl.vehicle_point[1])})`;
    c.dataset.value = String(cl.value_m);
    c.dataset.t = String(cl.t_s);
  } else {
    c.textContent = "— (no site)";
    c.dataset.value = "";
  }
  $("message").textContent = r.message;
  const w = $("warnings");
  w.replaceChildren(...[...r.warnings, ...r.notes].map((t) => el("li", {text: t})));
  const list = $("conflicts");
  list.replaceChildren(...r.conflicts.map((k) => el("li", {
    text: `${k.outline} × ${k.obstacle} (${k.kind}), t = ${fmt(k.t_start_s)}–${fmt(k.t_end_s)} s,` +
      ` at (${fmt(k.x_m)}, ${fmt(k.y_m)}) m`})));
  if (r.conflict_count > r.conflicts.length) {
    list.append(el("li", {text: `… ${r.conflict_count - r.conflicts.length} more`}));
  }
  const rows = r.indices.map((row) => el("tr", {}, [
    el("td", {className: "l", text: row.label}),
    el("td", {text: fmt(row.value), data: {key: row.key, value: JSON.stringify(row.value)}})]));
  $("indices").tBodies[0].replaceChildren(...rows);
  const slider = $("time");
  const n = r.frames ? r.frames.t.length : 1;
  slider.max = String(n - 1);
  S.frame = Math.min(S.frame, n - 1);
  slider.value = String(S.frame);
  timeLabel();
  $("timing").textContent = `edit → drawn ${Math.round(ms)} ms (server ${
    Math.round(r.compute_s.total * 1000)} ms)`;
  $("timing").dataset.ms = String(ms);
}

function timeLabel() {
  const f = S.result && S.result.frames;
  $("time-label").textContent = f ? `${fmt(f.t[S.frame])} s` : "—";
}

function renderPanel() {
  const sc = S.scenario;
  $("name").textContent = S.name;
  const path = sc.path || {};
  const pts = pathPoints();
  $("path-kind").textContent = `path: ${path.kind || "(default)"}`;
  $("speed").value = path.speed === undefined ? "" : String(path.speed);
  $("speed").disabled = path.speed === undefined;
  const gearKey = path.kind === "route" ? "gear" : "direction";
  $("gear").value = path[gearKey] === "reverse" ? "reverse" : "forward";
  $("gear-box").hidden = !pts;
  $("path-note").textContent = pts ? "" :
    `A ${path.kind || "default"} path is drawn, not dragged: load a file whose path is ` +
    "waypoints or a route to edit it here.";
  const body = $("points").tBodies[0];
  const rows = [];
  (pts || []).forEach((p, i) => {
    const leg = el("td");
    if (path.kind === "route" && i > 0) {
      const dirs = path.directions || Array(pts.length - 1).fill("forward");
      const sel = el("select", {onchange: (ev) => {
        path.directions = dirs.slice();
        path.directions[i - 1] = ev.target.value;
        edit();
      }}, ["forward", "reverse"].map((d) => el("option", {text: d, value: d})));
      sel.value = dirs[i - 1] || "forward";
      leg.append(sel);
      if (i > 1 && dirs[i - 1] !== dirs[i - 2]) leg.append(el("span", {text: " cusp"}));
    }
    rows.push(el("tr", {}, [
      el("td", {text: String(i)}),
      el("td", {}, [numberInput(p[0], (v) => { p[0] = v; edit(); })]),
      el("td", {}, [numberInput(p[1], (v) => { p[1] = v; edit(); })]),
      leg,
      el("td", {}, [el("button", {type: "button", text: "−", title: "remove this point",
                                 onclick: () => { if (removePoint(i)) edit(); }}),
                    el("button", {type: "button", text: "+", title: "a point after this one",
                                 onclick: () => {
                                   const q = pts[i + 1] || [2 * p[0] - pts[i - 1][0],
                                                            2 * p[1] - pts[i - 1][1]];
                                   insertPoint(i + 1, [round((p[0] + q[0]) / 2),
                                                       round((p[1] + q[1]) / 2)]);
                                   if (!pts[i + 2]) pts[i + 1] = [round(q[0]), round(q[1])];
                                   edit();
                                 }})]),
    ]));
  });
  body.replaceChildren(...rows);
  const site = sc.site || {};
  $("margin").value = site.margin === undefined ? "" : String(site.margin);
  const kinds = S.info.obstacle_kinds || ["wall", "rack", "keep_out"];
  $("obstacles").tBodies[0].replaceChildren(...obstacles().map((o, i) => {
    const kind = el("select", {onchange: (ev) => { o.kind = ev.target.value; edit(); }},
                    kinds.map((k) => el("option", {text: k, value: k})));
    kind.value = o.kind;
    return el("tr", {}, [
      el("td", {className: "l"}, [el("input", {type: "text", value: o.name,
                                               onchange: (ev) => { o.name = ev.target.value; edit(); }})]),
      el("td", {}, [kind]),
      el("td", {text: String((o.polygon || []).length)}),
      el("td", {}, [el("button", {type: "button", text: "delete",
                                 onclick: () => { obstacles().splice(i, 1); edit(); }})]),
    ]);
  }));
  renderVehicle();
}

function renderVehicle() {
  const sc = S.scenario;
  const v = sc.vehicle === undefined ? "active" : sc.vehicle;
  const kind = typeof v === "string" ? v : v.kind;
  const n = typeof v === "string" ? 1 : (Array.isArray(v.trailers) ? v.trailers.length : v.trailers);
  const vehicles = ["active", "passive"];
  if (!vehicles.includes(kind)) vehicles.push(kind);
  const vs = $("vehicle");
  vs.replaceChildren(...vehicles.map((k) => el("option", {text: k, value: k})));
  vs.value = kind;
  $("trailers").value = String(n);
  const cs = $("controller");
  const kinds = S.info.controllers || ["paper"];
  cs.replaceChildren(...kinds.map((k) => el("option", {text: k, value: k})));
  cs.value = (sc.controller && sc.controller.kind) || "paper";
  const geo = $("geometry");
  const defaults = S.info.geometry || {};
  geo.replaceChildren(...Object.keys(defaults).map((f) => el("label", {}, [
    el("span", {text: f}),
    el("input", {type: "number", step: "0.005", placeholder: fmt(defaults[f]),
                 value: sc.geometry && sc.geometry[f] !== undefined ? String(sc.geometry[f]) : "",
                 onchange: (ev) => {
                   const x = parseFloat(ev.target.value);
                   sc.geometry = sc.geometry || {};
                   if (Number.isFinite(x)) sc.geometry[f] = x; else delete sc.geometry[f];
                   if (!Object.keys(sc.geometry).length) delete sc.geometry;
                   edit();
                 }})])));
}

function setVehicle() {
  const kind = $("vehicle").value;
  const n = Math.max(1, Math.round(parseFloat($("trailers").value) || 1));
  const old = S.scenario.vehicle;
  if (n === 1) S.scenario.vehicle = kind;
  else if (old && typeof old === "object" && Array.isArray(old.trailers) &&
           old.trailers.length === n) S.scenario.vehicle = {...old, kind};
  else S.scenario.vehicle = {kind, trailers: n};
  edit();
}

// ----------------------------------------------------------------------------------------------
// files and the planner

async function save() {
  const name = $("save-name").value.trim() || S.name;
  setBusy(+1);
  let doc;
  try {
    doc = await call("/api/save", {name, scenario: clone(S.scenario)});
    if (doc.exists && window.confirm(`${name} exists in the save folder: replace it?`)) {
      doc = await call("/api/save", {name, scenario: clone(S.scenario), overwrite: true});
    }
  } finally {
    setBusy(-1);
  }
  if (doc.error) return showError(doc.error);
  showError(null);
  if (doc.saved) {
    $("saved").textContent = `saved to ${doc.saved}`;
    return;
  }
  const blob = new Blob([doc.toml], {type: "application/toml"});
  const a = el("a", {href: URL.createObjectURL(blob), download: doc.name});
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(a.href), 10000);
  $("saved").textContent = `downloaded ${doc.name}`;
}

async function load(ev) {
  const file = ev.target.files[0];
  ev.target.value = "";
  if (!file) return;
  const limit = (S.info.limits && S.info.limits.max_input_bytes) || 64 * 1024 * 1024;
  // at most one byte more than a scenario file may hold: the server's reader says it is too large
  setBusy(+1);  // (the page is not settled while it reads and sends the file)
  let doc;
  try {
    const bytes = await file.slice(0, limit + 1).arrayBuffer();
    const url = () => `/api/load?session=${encodeURIComponent(S.session)}&name=${
      encodeURIComponent(file.name)}`;
    doc = await post(url(), bytes, true);
    if (doc.expired) {
      await newSession();
      doc = await post(url(), bytes, true);
    }
  } finally {
    setBusy(-1);
  }
  if (doc.error) return showError(doc.error);
  showError(null);
  adopt(doc.scenario, doc.name);
}

function adopt(scenario, name) {
  S.scenario = scenario;
  S.name = name;
  $("save-name").value = name;
  S.result = null;
  S.revision += 1;  // a new scene: the axes fit it
  S.frame = 0;
  edit(true);
}

async function planToHere() {
  const goal = [parseFloat($("goal-x").value), parseFloat($("goal-y").value),
                (parseFloat($("goal-phi").value) || 0) * Math.PI / 180];
  if (!goal.every(Number.isFinite)) {
    return showError(["plan to here: place the goal first (mouse mode \"goal\", or type x and y)"]);
  }
  const generation = ++S.generation;
  $("plan-result").textContent = "planning…";
  const limit = (S.info.limits && S.info.limits.max_plan_seconds) || 10;
  setBusy(+1);
  let doc;
  try {
    doc = await call("/api/plan", {generation, name: S.name, scenario: clone(S.scenario),
                                   goal, time_limit: Math.min(5, limit)});
  } finally {
    setBusy(-1);
  }
  S.answered = Math.max(S.answered, generation);
  if (doc.superseded || doc.generation !== S.generation) {
    $("plan-result").textContent = "plan dropped: the scenario was edited meanwhile";
    return;
  }
  if (doc.error) {
    $("plan-result").textContent = "";
    return showError(doc.error);
  }
  const p = doc.result;
  $("plan-result").textContent = `${p.status}: ${p.message}`;
  if (p.scenario) {
    S.scenario = p.scenario;
    edit(true);
  }
}

// ----------------------------------------------------------------------------------------------
// start

function bind() {
  gd().addEventListener("mousedown", onDown, true);
  for (const r of document.querySelectorAll("input[name=mode]")) {
    r.addEventListener("change", () => { S.mode = r.value; });
  }
  $("time").addEventListener("input", (ev) => {
    S.frame = parseInt(ev.target.value, 10) || 0;
    timeLabel();
    drawBodies();
  });
  $("speed").addEventListener("change", (ev) => {
    const v = parseFloat(ev.target.value);
    if (Number.isFinite(v)) { S.scenario.path.speed = v; edit(); }
  });
  $("gear").addEventListener("change", (ev) => {
    const path = S.scenario.path;
    const key = path.kind === "route" ? "gear" : "direction";
    if (ev.target.value === "reverse") path[key] = "reverse"; else delete path[key];
    edit();
  });
  $("margin").addEventListener("change", (ev) => {
    const v = parseFloat(ev.target.value);
    if (Number.isFinite(v)) { ensureSite().margin = v; edit(); }
  });
  $("add-obstacle").addEventListener("click", () => {
    const site = ensureSite();
    const rg = ranges();
    const cx = rg ? (rg[0][0] + rg[0][1]) / 2 : 0, cy = rg ? (rg[1][0] + rg[1][1]) / 2 : 0;
    const h = rg ? Math.abs(rg[1][1] - rg[1][0]) / 20 : 0.2;
    const names = new Set(site.obstacles.map((o) => o.name));
    let k = site.obstacles.length + 1;
    while (names.has(`obstacle ${k}`)) k++;
    site.obstacles.push({name: `obstacle ${k}`, kind: "keep_out", polygon: [
      [round(cx - h), round(cy - h)], [round(cx + h), round(cy - h)],
      [round(cx + h), round(cy + h)], [round(cx - h), round(cy + h)]]});
    edit();
  });
  $("vehicle").addEventListener("change", setVehicle);
  $("trailers").addEventListener("change", setVehicle);
  $("controller").addEventListener("change", (ev) => {
    const old = S.scenario.controller || {};
    S.scenario.controller = old.kind === ev.target.value ? old : {kind: ev.target.value};
    edit();
  });
  $("save").addEventListener("click", save);
  $("load").addEventListener("change", load);
  $("revert").addEventListener("click", () => adopt(clone(S.initial), S.info.name));
  $("plan").addEventListener("click", planToHere);
  for (const id of ["goal-x", "goal-y", "goal-phi"]) $(id).addEventListener("change", () => drawScene());
}

async function start() {
  bind();
  try {
    S.info = await newSession();
  } catch (e) {
    return showError([String(e.message)]);
  }
  S.initial = clone(S.info.scenario);
  $("save").title = S.info.save_dir ? "write the file into the studio's save folder"
    : "download the file";
  adopt(clone(S.info.scenario), S.info.name);
}

// what the tests and the screenshot script read
window.studio = {
  state: S,
  scenario: () => clone(S.scenario),
  // the viewport pixel of a point of the plot [m] (null before the first drawing)
  pixel: (x, y) => toPixel(x, y),
  handlePixel(kind, i, j) {
    const h = handles().find((q) => q.kind === kind && q.i === i && (j === undefined || q.j === j));
    return h ? toPixel(h.xy[0], h.xy[1]) : null;
  },
  // the newest edit is answered (drawn, or refused in the error line) and nothing is pending
  settled: () => !S.pending && S.busy === 0 && S.answered === S.generation,
};

document.addEventListener("DOMContentLoaded", start);
