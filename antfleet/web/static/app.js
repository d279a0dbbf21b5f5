// antfleet dashboard: one server-sent event stream in, DOM and SVG out. No framework.
// Every text from the bus is set with textContent, never parsed as HTML.
"use strict";

const SVG = "http://www.w3.org/2000/svg";
const COLORS = ["#d9480f", "#2b8a3e", "#1c7ed6", "#ae3ec9", "#f08c00", "#0c8599",
                "#e64980", "#5c940d", "#3b5bdb", "#862e9c"];
const S = { robots: {}, plans: {}, orders: {}, events: [], kpis: {}, now: null, mapSeq: 0,
            map: null, allowSubmit: false, sort: { key: "due", dir: 1 }, ordersDirty: true,
            lastOrdersDraw: 0, colors: {}, view: null, picked: null };

function el(tag, attrs, ...kids) {
  const e = tag.startsWith("svg:") ? document.createElementNS(SVG, tag.slice(4))
                                   : document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (v !== null && v !== undefined) e.setAttribute(k, v);
  }
  for (const k of kids) e.append(k instanceof Node ? k : document.createTextNode(String(k)));
  return e;
}
const $ = (sel) => document.querySelector(sel);
const fmt = (v, d = 1) => (v === null || v === undefined ? "–" : Number(v).toFixed(d));
const pct = (v) => (v === null || v === undefined ? "–" : (100 * v).toFixed(0) + " %");
// A robot keeps its colour across reloads: it is a hash of its id, not of arrival order.
const color = (rid) => S.colors[rid] || (S.colors[rid] = COLORS[
  [...rid].reduce((h, ch) => (h * 31 + ch.charCodeAt(0)) >>> 0, 7) % COLORS.length]);

// ---- the stream -------------------------------------------------------------------------
function connect() {
  const es = new EventSource("/api/stream");
  es.addEventListener("open", () => { $("#link").textContent = "live"; $("#link").className = "up"; });
  es.addEventListener("error", () => { $("#link").textContent = "reconnecting"; $("#link").className = "down"; });
  es.addEventListener("hello", (e) => {
    const h = JSON.parse(e.data);
    $("#fleet").textContent = h.fleet;
    S.allowSubmit = h.allow_submit;
    $("#submit-pane").hidden = !h.allow_submit;
    $("#mode").textContent = h.allow_submit ? `submitting as ${h.client_id}` : "read-only";
    S.ordersDirty = true;
  });
  es.addEventListener("frame", (e) => onFrame(JSON.parse(e.data)));
}

function onFrame(f) {
  S.now = f.now;
  $("#clock").textContent = `t = ${fmt(f.now)} s`;
  const d = $("#dispatcher");
  d.textContent = f.dispatcher_alive ? "dispatcher up" : "dispatcher down";
  d.className = f.dispatcher_alive ? "up" : "down";
  for (const p of f.plans) S.plans[p.robot_id] = p;
  for (const o of f.orders) S.orders[o.order_id] = o;
  if (f.orders.length) S.ordersDirty = true;
  S.robots = {};
  for (const r of f.robots) S.robots[r.robot_id] = r;
  S.kpis = f.kpis;
  if (f.events.length) addEvents(f.events);
  if (f.map_seq !== S.mapSeq) { S.mapSeq = f.map_seq; loadMap(); }
  drawRobots();
  drawRobotTable();
  drawKpis();
  const t = performance.now();
  if (S.ordersDirty || t - S.lastOrdersDraw > 1000) { drawOrders(); S.lastOrdersDraw = t; }
}

// ---- map --------------------------------------------------------------------------------
async function loadMap() {
  const res = await fetch("/api/map");
  if (!res.ok) return;
  const m = await res.json();
  S.map = m;
  drawGrid(m);
  drawRoadmap(m);
  drawStations(m);
  if (!S.view) fit();
}

function drawGrid(m) {
  const c = document.createElement("canvas");
  c.width = m.width; c.height = m.height;
  const ctx = c.getContext("2d");
  const img = ctx.createImageData(m.width, m.height);
  let i = 0, occupied = false;
  for (const run of m.occupancy_rle) {
    const shade = occupied ? 70 : 250;
    for (let k = 0; k < run && i < m.width * m.height; k++, i++) {
      const row = Math.floor(i / m.width), col = i % m.width;
      const p = ((m.height - 1 - row) * m.width + col) * 4;  // grid row 0 is the bottom
      img.data[p] = img.data[p + 1] = img.data[p + 2] = shade; img.data[p + 3] = 255;
    }
    occupied = !occupied;
  }
  ctx.putImageData(img, 0, 0);
  const w = m.width * m.resolution, h = m.height * m.resolution;
  const layer = $("#layer-grid");
  layer.replaceChildren(el("svg:image", { href: c.toDataURL(), x: m.origin_x,
    y: -(m.origin_y + h), width: w, height: h, preserveAspectRatio: "none",
    style: "image-rendering: pixelated" }));
}

function drawRoadmap(m) {
  const layer = $("#layer-roadmap");
  if (m.edges.length > 20000) { layer.replaceChildren(); return; }
  let d = "";
  for (const [a, b] of m.edges) {
    const p = m.nodes[a], q = m.nodes[b];
    if (p && q) d += `M${p[0]},${-p[1]}L${q[0]},${-q[1]}`;
  }
  layer.replaceChildren(el("svg:path", { d, class: "roadmap" }));
}

function drawStations(m) {
  const layer = $("#layer-stations"), list = $("#stations");
  layer.replaceChildren(); list.replaceChildren();
  for (const s of m.stations) {
    const dock = s.name.startsWith("dock");
    const shape = dock ? el("svg:rect", { x: s.x - 0.2, y: -s.y - 0.2, width: 0.4, height: 0.4 })
                       : el("svg:circle", { cx: s.x, cy: -s.y, r: 0.22 });
    const g = el("svg:g", { class: "station" + (dock ? " dock" : ""), "data-station": s.name },
                 el("svg:title", {}, `${s.name} (${fmt(s.x, 2)}, ${fmt(s.y, 2)})`), shape,
                 el("svg:text", { x: s.x + 0.3, y: -s.y + 0.15 }, s.name));
    g.addEventListener("click", () => pickStation(s.name));
    layer.append(g);
    list.append(el("option", { value: s.name }));
  }
}

function pickStation(name) {
  $("#f-station").value = name;
  for (const g of document.querySelectorAll(".station")) {
    g.classList.toggle("picked", g.dataset.station === name);
  }
}

function drawRobots() {
  const paths = $("#layer-paths"), layer = $("#layer-robots"), holds = $("#layer-holds");
  paths.replaceChildren(); layer.replaceChildren(); holds.replaceChildren();
  for (const r of Object.values(S.robots)) {
    if (r.x === undefined) continue;
    const c = color(r.robot_id);
    drawPath(paths, r, c);
    drawHolds(holds, r, c);
    const deg = -(r.theta * 180) / Math.PI;
    const fp = r.footprint;
    const body = fp.shape === "circle"
      ? el("svg:circle", { r: fp.radius, fill: c })
      : el("svg:rect", { x: -fp.length / 2, y: -fp.width / 2, width: fp.length,
                         height: fp.width, fill: c, rx: 0.04 });
    const half = fp.shape === "circle" ? fp.radius : fp.length / 2;
    const nose = el("svg:path", { class: "nose",
      d: `M${half * 0.9},0L${half * 0.2},${-half * 0.35}L${half * 0.2},${half * 0.35}Z` });
    const g = el("svg:g", { class: "robot" + (r.alive ? "" : " lost"), "data-robot": r.robot_id,
      "data-x": r.x.toFixed(3), "data-y": r.y.toFixed(3),
      transform: `translate(${r.x},${-r.y}) rotate(${deg})` },
      el("svg:title", {}, `${r.robot_id}: ${r.mode}${r.task_id ? " " + r.task_id : ""}`),
      body, nose);
    layer.append(g, el("svg:text", { class: "robot-label", x: r.x + 0.4, y: -r.y - 0.4 },
                       r.robot_id));
  }
}

function drawPath(layer, r, c) {
  const p = S.plans[r.robot_id];
  if (!p || !p.points.length) return;
  const from = r.on_plan ? r.waypoint_index : 0;
  const nextIdx = r.next ? r.next.waypoint_index : -1;
  const rest = [[r.x, r.y, from]].concat(p.points.filter((q) => q[2] > from));
  const toNext = rest.filter((q) => q[2] <= nextIdx);
  const line = (pts, cls) => el("svg:polyline", { class: cls, stroke: c,
    points: pts.map((q) => `${q[0]},${-q[1]}`).join(" ") });
  layer.append(line(rest, "path"));
  if (r.next) {
    if (toNext.length > 0) layer.append(line(toNext.concat([[r.next.x, r.next.y, nextIdx]]), "path next"));
    layer.append(el("svg:circle", { class: "target", cx: r.next.x, cy: -r.next.y, r: 0.35,
                                    stroke: c },
                    el("svg:title", {}, `${r.robot_id} next: ${r.next.order_id}/${r.next.task_id}`)));
  }
}

function drawHolds(layer, r, c) {
  const p = S.plans[r.robot_id];
  if (!p) return;
  const from = r.on_plan ? r.waypoint_index : 0;
  for (const h of p.holds || []) {
    if (h.last_index < from) continue;
    layer.append(el("svg:rect", { class: "hold", fill: c, x: h.x - 0.09, y: -h.y - 0.09,
                                  width: 0.18, height: 0.18, "data-robot": r.robot_id },
      el("svg:title", {}, `${r.robot_id} holds here ${fmt(h.from)}–${fmt(h.until)} s`)));
  }
}

// pan and zoom by the viewBox, in map metres
function setView(v) {
  S.view = v;
  $("#map").setAttribute("viewBox", `${v.x} ${v.y} ${v.w} ${v.h}`);
}
function fit() {
  const m = S.map;
  if (!m) return;
  const w = m.width * m.resolution, h = m.height * m.resolution, pad = 0.5;
  setView({ x: m.origin_x - pad, y: -(m.origin_y + h) - pad, w: w + 2 * pad, h: h + 2 * pad });
}
function installPanZoom() {
  const svg = $("#map");
  let drag = null;
  svg.addEventListener("wheel", (e) => {
    e.preventDefault();
    if (!S.view) return;
    const k = e.deltaY > 0 ? 1.15 : 1 / 1.15, b = svg.getBoundingClientRect(), v = S.view;
    const fx = (e.clientX - b.left) / b.width, fy = (e.clientY - b.top) / b.height;
    const w = v.w * k, h = v.h * k;
    setView({ x: v.x + (v.w - w) * fx, y: v.y + (v.h - h) * fy, w, h });
  }, { passive: false });
  svg.addEventListener("pointerdown", (e) => {
    if (e.target.closest(".station")) return;
    drag = { x: e.clientX, y: e.clientY, v: S.view };
    svg.classList.add("dragging");
  });
  window.addEventListener("pointermove", (e) => {
    if (!drag || !drag.v) return;
    const b = svg.getBoundingClientRect();
    const s = Math.max(drag.v.w / b.width, drag.v.h / b.height);
    setView({ ...drag.v, x: drag.v.x - (e.clientX - drag.x) * s,
              y: drag.v.y - (e.clientY - drag.y) * s });
  });
  window.addEventListener("pointerup", () => { drag = null; svg.classList.remove("dragging"); });
  svg.addEventListener("dblclick", fit);
}

// ---- panels -----------------------------------------------------------------------------
function drawRobotTable() {
  const body = $("#robots tbody");
  const robots = Object.values(S.robots).sort((a, b) => (a.robot_id < b.robot_id ? -1 : 1));
  body.replaceChildren(...robots.map((r) => el("tr",
    { "data-robot": r.robot_id, class: r.alive ? "" : "lost" },
    el("td", { style: `color:${color(r.robot_id)}` }, r.robot_id + (r.alive ? "" : " (lost)")),
    el("td", {}, r.mode || "–"), el("td", {}, r.task_id || "–"),
    el("td", {}, r.next ? `${r.next.order_id}/${r.next.task_id}` : "–"),
    el("td", {}, fmt(r.speed, 2) + " m/s"), el("td", {}, r.battery === null ? "–" : pct(r.battery)),
    el("td", {}, fmt(r.distance_m) + " m"))));
}

function drawKpis() {
  const k = S.kpis, by = k.orders_by_state || {};
  const items = [["completion", pct(k.completion)], ["on time", pct(k.on_time)],
    ["orders", Object.entries(by).map(([s, n]) => `${s} ${n}`).join(", ") || "none"],
    ["plans", k.plans], ["replans asked", k.replans_requested], ["conflicts", k.conflicts],
    ["deadlocks", `${k.deadlocks_resolved} resolved, ${k.deadlocks_unresolved} not`],
    ["f1 length", fmt(k.f1_m) + " m"], ["f2 makespan", k.f2_s == null ? "–" : fmt(k.f2_s) + " s"],
    ["f3 turns", k.f3_turns], ["f4 smoothness", fmt(k.f4_rad) + " rad"],
    ["dropped", k.dropped]];
  $("#kpis").replaceChildren(...items.map(([n, v]) =>
    el("span", { class: "kpi", "data-kpi": n }, n, el("b", {}, v))));
}

function addEvents(events) {
  const list = $("#events");
  for (const e of events) {
    const t = e.t === null ? "" : `${fmt(e.t)} `;
    list.prepend(el("li", {}, `${t}${e.who} ${e.what}${e.reason ? ": " + e.reason : ""}`));
  }
  while (list.children.length > 200) list.lastChild.remove();
}

// ---- orders -----------------------------------------------------------------------------
function slack(o) { return o.eta === null || o.due === null ? null : o.due - o.eta; }

function visibleOrders() {
  const want = $("#o-state").value, text = $("#o-text").value.trim().toLowerCase();
  let rows = Object.values(S.orders).filter((o) => {
    if (want === "open" && o.final) return false;
    if (want === "final" && !o.final) return false;
    if (want === "marked" && !o.late) return false;
    if (!["", "open", "final", "marked"].includes(want) && o.state !== want) return false;
    if (!text) return true;
    const hay = [o.order_id, o.owner || "", ...o.robots, ...o.tasks.map((t) => t.station)];
    return hay.some((h) => h.toLowerCase().includes(text));
  });
  const { key, dir } = S.sort;
  const val = (o) => (key === "slack" ? slack(o) : key === "robots" ? o.robots.join(",") : o[key]);
  rows.sort((a, b) => {
    const x = val(a), y = val(b);
    if (x === y) return a.order_id < b.order_id ? -1 : 1;
    if (x === null || x === undefined) return 1;
    if (y === null || y === undefined) return -1;
    return (x < y ? -1 : 1) * dir;
  });
  return rows;
}

function drawOrders() {
  S.ordersDirty = false;
  const rows = visibleOrders();
  $("#o-count").textContent = `${rows.length} of ${Object.keys(S.orders).length}`;
  $("#orders tbody").replaceChildren(...rows.slice(0, 500).map(orderRow));
  for (const th of document.querySelectorAll("#orders th[data-sort]")) {
    th.classList.toggle("sorted", th.dataset.sort === S.sort.key);
    th.classList.toggle("asc", S.sort.dir > 0);
  }
}

function orderRow(o) {
  const base = o.accepted_at || 0;
  const tasks = o.tasks.map((t) =>
    `${t.station} [${fmt(t.earliest - base, 0)}–${fmt(t.latest - base, 0)}] ${t.state}`).join("; ");
  const sl = slack(o);
  const act = el("td", {});
  if (S.allowSubmit && !o.final) {
    const b = el("button", { class: "cancel", "data-order": o.order_id, type: "button" }, "cancel");
    b.addEventListener("click", () => cancelOrder(o.order_id));
    act.append(b);
  }
  const state = el("td", { class: `state state-${o.state}` }, o.state);
  if (o.late) state.append(" ", el("span", { class: "badge late" }, "LATE"));
  return el("tr", { "data-order": o.order_id, "data-state": o.state,
                    class: o.late ? "late" : "", title: o.reason || "" },
    el("td", {}, o.order_id), state, el("td", { class: "tasks" }, tasks || "–"),
    el("td", {}, fmt(o.eta)), el("td", {}, fmt(o.due)),
    el("td", {}, sl === null ? "–" : fmt(sl)), el("td", {}, o.robots.join(", ") || "–"),
    el("td", {}, o.owner || "–"), act);
}

// ---- actions ----------------------------------------------------------------------------
async function post(path, body) {
  const box = $("#result");
  box.className = ""; box.textContent = "…"; box.removeAttribute("data-code");
  let reply;
  try {
    const res = await fetch(path, { method: "POST", headers: { "Content-Type": "application/json" },
                                    body: JSON.stringify(body) });
    reply = await res.json();
  } catch (err) {
    reply = { ok: false, code: "unreachable", message: String(err) };
  }
  if (reply.ok) {
    box.className = "ok";
    box.dataset.order = reply.order_id;
    box.textContent = `${path.endsWith("cancel") ? "cancelled" : "accepted"} ${reply.order_id}` +
      (reply.state ? ` (${reply.state})` : "");
  } else {
    box.className = "err";
    box.dataset.code = reply.code;
    box.textContent = `rejected${reply.order_id ? " " + reply.order_id : ""}: ${reply.code}: ${reply.message}`;
  }
  return reply;
}

function submitOrder(e) {
  e.preventDefault();
  post("/api/submit", { order_id: $("#f-order").value.trim() || null,
    station: $("#f-station").value.trim(), earliest: $("#f-earliest").value,
    latest: $("#f-latest").value, service: $("#f-service").value });
}

function cancelOrder(oid) { post("/api/cancel", { order_id: oid }); }

// ---- start ------------------------------------------------------------------------------
installPanZoom();
$("#submit-form").addEventListener("submit", submitOrder);
$("#o-state").addEventListener("change", drawOrders);
$("#o-text").addEventListener("input", drawOrders);
for (const th of document.querySelectorAll("#orders th[data-sort]")) {
  th.addEventListener("click", () => {
    const key = th.dataset.sort;
    S.sort = { key, dir: S.sort.key === key ? -S.sort.dir : 1 };
    drawOrders();
  });
}
connect();
