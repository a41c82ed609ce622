// NavGraphApp: graph editor and run viewer (plain JavaScript, one canvas, no dependencies).
// The server (signloc/webapp/server.py) owns the graph; every edit is sent as a list of
// operations and the server answers with the patch to apply here (docs/navgraphapp.md).
"use strict";

const KIND_COLOR = { intersection: "#1f77b4", terminal: "#17becf", place: "#2ca02c",
  portal: "#d62728", floor: "#7f7f7f", building: "#8c564b", world: "#000000" };
const EDGE_COLOR = { path: "#555555", access: "#ff7f0e", contains: "#bbbbbb" };
const VERTICAL_COLOR = "#9467bd";
const VERTICAL_CATS = new Set(["stairs", "lift", "escalator", "ramp"]);
const HIT_PX = 7;

const $ = (id) => document.getElementById(id);
const key = (id) => (typeof id === "number" ? "i" : "s") + id;
const ekey = (u, v) => key(u) + "|" + key(v);

const app = {
  ready: false, loadMs: null, rev: 0, readonly: false,
  nodes: new Map(), edges: new Map(), layers: [], layer: "outdoor", plans: [],
  view: { cx: 0, cy: 0, s: 1 }, tool: "select", sel: new Set(), selEdge: null,
  chain: null, drag: null, box: null, pan: null, issues: [], frames: [], frame: 0,
  particles: new Map(), playing: null, dirtyDraw: true, lastDrawMs: 0, drawCount: 0,
};
window.app = app;

// ----- HTTP -------------------------------------------------------------------------------
const TOKEN = new URLSearchParams(location.search).get("token") || "";

async function api(path, body) {
  const headers = { "X-Signloc-Token": TOKEN };
  const opts = body === undefined ? { headers } : { method: "POST", body: JSON.stringify(body),
    headers: { ...headers, "Content-Type": "application/json" } };
  const r = await fetch(path, opts);
  let data = null;
  try { data = await r.json(); } catch (e) { data = { error: `HTTP ${r.status}` }; }
  if (!r.ok) { const err = new Error(data.error || `HTTP ${r.status}`); err.status = r.status; throw err; }
  return data;
}

function status(text, cls) {
  const el = $("status");
  el.textContent = text; el.className = cls || ""; el.title = text;
}

// ----- data -------------------------------------------------------------------------------
// Nodes share one shape (hidden class), so the drawing loops over thousands stay fast.
class GNode {
  constructor(r) {
    this.id = r.id; this.kind = r.kind; this.pos = r.pos; this.layer = r.layer;
    this.label = r.label ?? null; this.aliases = r.aliases ?? null; this.category = r.category ?? null;
    this.floor = r.floor ?? null; this.building = r.building ?? null;
    this.rings = r.rings ?? null; this.has_polygon = !!r.has_polygon;
    this.hide = false; // being dragged: left out of the drag's background bitmap
  }
}

function setGraph(g) {
  app.nodes.clear(); app.edges.clear();
  for (const n of g.nodes) app.nodes.set(key(n.id), new GNode(n));
  for (const e of g.edges) app.edges.set(ekey(e.source, e.target), e);
  app.rev = g.rev; app.readonly = g.readonly; app.plans = g.plans; app.layers = g.layers;
  app.meta = g.meta; app.nodeKinds = g.node_kinds; app.layerAttrs = g.layer_attrs;
  for (const p of app.plans) { p.img = new Image(); p.img.onload = redraw; p.img.src = p.url; }
  rebuild();
  updateButtons(g);
}

function applyPatch(p) {
  for (const e of p.edges) {
    if (e.deleted) app.edges.delete(ekey(e.source, e.target));
    else app.edges.set(ekey(e.source, e.target), e);
  }
  for (const n of p.nodes) {
    if (n.deleted) { app.nodes.delete(key(n.id)); app.sel.delete(key(n.id)); }
    else app.nodes.set(key(n.id), new GNode(n));
  }
  app.rev = p.rev;
  if (app.selEdge && !app.edges.has(app.selEdge)) app.selEdge = null;
  const layers = new Set(app.layers);
  for (const n of app.nodes.values()) layers.add(n.layer);
  app.layers = [...layers].sort((a, b) => (a !== "outdoor") - (b !== "outdoor") || (a < b ? -1 : a > b));
  rebuild();
  updateButtons(p);
  showProps();
}

function updateButtons(p) {
  $("undo").disabled = !p.can_undo; $("redo").disabled = !p.can_redo;
  $("save").textContent = p.dirty ? "Save*" : "Save";
}

function isConnector(n) { return n.kind === "place" && VERTICAL_CATS.has(n.category); }

// Per-layer node lists and the undirected edge segments to draw (rebuilt after each change).
function rebuild() {
  app.byLayer = new Map();
  for (const n of app.nodes.values()) {
    if (!app.byLayer.has(n.layer)) app.byLayer.set(n.layer, []);
    app.byLayer.get(n.layer).push(n);
  }
  app.segs = [];
  for (const [k, e] of app.edges) {
    const a = app.nodes.get(key(e.source)), b = app.nodes.get(key(e.target));
    if (!a || !b || e.kind === "contains") continue;
    const rk = ekey(e.target, e.source);
    if (app.edges.has(rk) && rk < k) continue; // draw a two-way edge once
    // walkable edges that change floor (a non-walkable access edge, say entrance → building, is not)
    const walkable = e.kind === "path" || (e.kind === "access" && (isConnector(a) || isConnector(b)));
    const vertical = walkable && (a.layer !== b.layer || Math.abs(a.pos[2] - b.pos[2]) > 0.5);
    app.segs.push({ k, a, b, kind: e.kind, vertical });
  }
  fillLayers();
  redraw();
}

function fillLayers() {
  const sel = $("layer");
  const want = app.layers.join("\n");
  if (sel.dataset.layers !== want) {
    sel.innerHTML = "";
    for (const l of app.layers) {
      const o = document.createElement("option");
      const n = (app.byLayer.get(l) || []).length;
      o.value = l; o.textContent = `${l} (${n})`; sel.appendChild(o);
    }
    sel.dataset.layers = want;
  }
  for (const o of sel.options) o.textContent = `${o.value} (${(app.byLayer.get(o.value) || []).length})`;
  if (!app.layers.includes(app.layer)) app.layer = app.layers[0] || "outdoor";
  sel.value = app.layer;
}

function layerAttrs(layer) {
  if (layer === "outdoor") return { floor: null, building: null };
  if (app.layerAttrs && app.layerAttrs[layer]) return app.layerAttrs[layer];
  const i = layer.indexOf("/");
  return i < 0 ? { floor: layer, building: null } : { building: layer.slice(0, i), floor: layer.slice(i + 1) };
}

function layerZ(layer) {
  const ns = app.byLayer.get(layer) || [];
  if (!ns.length) return 0;
  const zs = ns.map((n) => n.pos[2]).sort((a, b) => a - b);
  return zs[zs.length >> 1];
}

// ----- view -------------------------------------------------------------------------------
const canvas = $("map");
const ctx = canvas.getContext("2d");
// A copy of the last full drawing: while panning or zooming a large graph, frames shift
// and scale this bitmap instead of redrawing every node (full redraw when the motion stops).
const cache = { canvas: document.createElement("canvas"), valid: false };
const FAST_ABOVE_MS = 20; // use the bitmap when a full drawing takes longer than this

function toScreen(x, y) {
  const v = app.view;
  return [(x - v.cx) * v.s + app.cw / 2, (v.cy - y) * v.s + app.ch / 2];
}
function toWorld(px, py) {
  const v = app.view;
  return [(px - app.cw / 2) / v.s + v.cx, v.cy - (py - app.ch / 2) / v.s];
}
app.screenOf = (id) => {
  const n = app.nodes.get(key(id)); if (!n) return null;
  const r = canvas.getBoundingClientRect(); const [x, y] = toScreen(n.pos[0], n.pos[1]);
  return [r.left + x, r.top + y];
};

function fit(nodes) {
  let x0 = Infinity, y0 = Infinity, x1 = -Infinity, y1 = -Infinity;
  for (const n of nodes) {
    if (n.kind === "world") continue;
    x0 = Math.min(x0, n.pos[0]); x1 = Math.max(x1, n.pos[0]);
    y0 = Math.min(y0, n.pos[1]); y1 = Math.max(y1, n.pos[1]);
  }
  for (const p of app.plans) {
    if (p.layer && p.layer !== app.layer) continue;
    for (const [u, v] of [[0, 0], [p.width, 0], [0, p.height], [p.width, p.height]]) {
      const x = p.affine[0][0] * u + p.affine[0][1] * v + p.affine[0][2];
      const y = p.affine[1][0] * u + p.affine[1][1] * v + p.affine[1][2];
      x0 = Math.min(x0, x); x1 = Math.max(x1, x); y0 = Math.min(y0, y); y1 = Math.max(y1, y);
    }
  }
  if (!isFinite(x0)) { x0 = -50; x1 = 50; y0 = -50; y1 = 50; }
  const w = Math.max(x1 - x0, 10), h = Math.max(y1 - y0, 10);
  app.view.cx = (x0 + x1) / 2; app.view.cy = (y0 + y1) / 2;
  app.view.s = 0.9 * Math.min(app.cw / w, app.ch / h);
  redraw();
}

function redraw() {
  if (!app.dirtyDraw) { app.dirtyDraw = true; requestAnimationFrame(draw); }
}

function resize() {
  const dpr = window.devicePixelRatio || 1;
  app.cw = canvas.clientWidth; app.ch = canvas.clientHeight;
  canvas.width = Math.round(app.cw * dpr);
  canvas.height = Math.round(app.ch * dpr);
  redraw();
}

function visible(n, m) {
  const [x, y] = toScreen(n.pos[0], n.pos[1]);
  return x > -m && y > -m && x < app.cw + m && y < app.ch + m;
}

function segOff(x0, y0, x1, y1) {
  const W = app.cw, H = app.ch;
  return (x0 < 0 && x1 < 0) || (y0 < 0 && y1 < 0) || (x0 > W && x1 > W) || (y0 > H && y1 > H);
}

function drawPlans(dpr) {
  const v = app.view, W = app.cw, H = app.ch;
  for (const p of app.plans) {
    if ((p.layer && p.layer !== app.layer) || !p.img.complete || !p.img.naturalWidth) continue;
    const A = p.affine, s = v.s;
    ctx.setTransform(dpr * s * A[0][0], -dpr * s * A[1][0], dpr * s * A[0][1], -dpr * s * A[1][1],
      dpr * (s * (A[0][2] - v.cx) + W / 2), dpr * (-s * (A[1][2] - v.cy) + H / 2));
    ctx.globalAlpha = 0.85;
    ctx.drawImage(p.img, 0, 0, p.width, p.height);
    ctx.globalAlpha = 1;
  }
  ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
}

function ringPath(rings) {
  for (const ring of rings) {
    ring.forEach(([x, y], i) => { const [sx, sy] = toScreen(x, y); i ? ctx.lineTo(sx, sy) : ctx.moveTo(sx, sy); });
    ctx.closePath();
  }
}

function drawPolygons(nodes, alpha) {
  for (const n of nodes) {
    if (!n.rings) continue;
    ctx.beginPath(); ringPath(n.rings);
    if (n.kind === "place") {
      ctx.fillStyle = VERTICAL_CATS.has(n.category) ? `rgba(148,103,189,${0.25 * alpha})` : `rgba(44,160,44,${0.12 * alpha})`;
      ctx.fill();
      ctx.strokeStyle = `rgba(80,120,80,${0.5 * alpha})`; ctx.lineWidth = 0.8; ctx.stroke();
    } else {
      ctx.strokeStyle = n.kind === "building" ? `rgba(140,86,75,${0.8 * alpha})` : `rgba(60,60,60,${0.9 * alpha})`;
      ctx.lineWidth = n.kind === "floor" ? 1.6 : 1.1; ctx.stroke();
    }
  }
}

// The edges touching the current layer, or (others) those that do not.
function drawSegments(others, alpha, segments) {
  const groups = {}, layer = app.layer, hiding = app.hiding;
  for (const sg of segments || app.segs) {
    const on = sg.a.layer === layer || sg.b.layer === layer;
    if (others === on) continue;
    const g = sg.vertical ? "vertical" : sg.kind;
    (groups[g] = groups[g] || []).push(sg);
  }
  for (const [g, segs] of Object.entries(groups)) {
    ctx.beginPath();
    const v = app.view, W2 = app.cw / 2, H2 = app.ch / 2;
    for (const sg of segs) { // toScreen inlined: this loop runs over every edge
      if (hiding && (sg.a.hide || sg.b.hide)) continue;
      const p = sg.a.pos, q = sg.b.pos;
      const x0 = (p[0] - v.cx) * v.s + W2, y0 = (v.cy - p[1]) * v.s + H2;
      const x1 = (q[0] - v.cx) * v.s + W2, y1 = (v.cy - q[1]) * v.s + H2;
      if (segOff(x0, y0, x1, y1)) continue;
      ctx.moveTo(x0, y0); ctx.lineTo(x1, y1);
    }
    ctx.globalAlpha = alpha;
    ctx.strokeStyle = g === "vertical" ? VERTICAL_COLOR : EDGE_COLOR[g] || "#555";
    ctx.lineWidth = g === "vertical" ? 2.5 : segs.length > 3000 ? 1 : 1.2; // 1 px: the fast hairline path
    ctx.setLineDash(g === "access" ? [4, 3] : []);
    ctx.stroke();
  }
  ctx.setLineDash([]); ctx.globalAlpha = 1;
}

function nodeRadius(n) { return n.kind === "place" || n.kind === "portal" ? 4 : 3; }

function drawNodes(nodes, alpha) {
  const byKind = {}, v = app.view, W = app.cw, H = app.ch;
  for (const n of nodes) {
    if (n.kind === "floor" || n.kind === "world" || (app.hiding && n.hide)) continue;
    const x = (n.pos[0] - v.cx) * v.s + W / 2, y = (v.cy - n.pos[1]) * v.s + H / 2;
    if (x < -10 || y < -10 || x > W + 10 || y > H + 10) continue;
    (byKind[n.kind] = byKind[n.kind] || []).push(n);
  }
  ctx.globalAlpha = alpha;
  const many = Object.values(byKind).reduce((a, ns) => a + ns.length, 0) > 3000;
  for (const [kind, ns] of Object.entries(byKind)) {
    ctx.beginPath();
    for (const n of ns) {
      const [x, y] = toScreen(n.pos[0], n.pos[1]), r = many ? 2 : nodeRadius(n);
      if (many) ctx.rect(x - r, y - r, 2 * r, 2 * r); // thousands on screen: squares draw fastest
      else if (kind === "portal") { ctx.moveTo(x, y - r); ctx.lineTo(x + r, y); ctx.lineTo(x, y + r); ctx.lineTo(x - r, y); ctx.closePath(); }
      else if (kind === "terminal") { ctx.rect(x - r, y - r, 2 * r, 2 * r); }
      else { ctx.moveTo(x + r, y); ctx.arc(x, y, r, 0, 2 * Math.PI); }
    }
    ctx.fillStyle = KIND_COLOR[kind] || "#000"; ctx.fill();
  }
  ctx.globalAlpha = 1;
}

function drawLabels(nodes) {
  if (app.view.s < 1.5 && nodes.length > 300) return;
  ctx.font = "11px system-ui, sans-serif"; ctx.textBaseline = "middle";
  const taken = []; // placed label boxes: skip labels that would overlap
  for (const n of nodes) {
    if (!n.label || n.kind === "floor" || n.kind === "world" || (app.hiding && n.hide) || !visible(n, 0)) continue;
    const [x, y] = toScreen(n.pos[0], n.pos[1]);
    const text = n.label.length > 28 ? n.label.slice(0, 27) + "…" : n.label;
    const w = ctx.measureText(text).width, bx = x + 6, by = y - 7;
    if (taken.some((b) => bx < b[0] + b[2] && bx + w > b[0] && by < b[1] + 14 && by + 14 > b[1])) continue;
    taken.push([bx, by, w, 14]);
    ctx.fillStyle = "rgba(255,255,255,0.75)"; ctx.fillRect(bx - 1, by, w + 2, 14);
    ctx.fillStyle = "#222"; ctx.fillText(text, bx, y);
    if (taken.length > 400) break;
  }
}

function drawSelection() {
  ctx.lineWidth = 2; ctx.strokeStyle = "#ffbf00";
  ctx.beginPath();
  for (const k of app.sel) {
    const n = app.nodes.get(k); if (!n) continue;
    const [x, y] = toScreen(n.pos[0], n.pos[1]);
    ctx.moveTo(x + 8, y); ctx.arc(x, y, 8, 0, 2 * Math.PI);
  }
  ctx.stroke();
  if (app.selEdge) {
    const e = app.edges.get(app.selEdge);
    const a = e && app.nodes.get(key(e.source)), b = e && app.nodes.get(key(e.target));
    if (a && b) {
      ctx.lineWidth = 5; ctx.strokeStyle = "rgba(255,191,0,0.8)"; ctx.beginPath();
      ctx.moveTo(...toScreen(a.pos[0], a.pos[1])); ctx.lineTo(...toScreen(b.pos[0], b.pos[1])); ctx.stroke();
    }
  }
  if (app.chain) {
    const n = app.nodes.get(app.chain);
    if (n && app.mouse) {
      ctx.setLineDash([5, 4]); ctx.lineWidth = 1.5; ctx.strokeStyle = "#2b6cb0"; ctx.beginPath();
      ctx.moveTo(...toScreen(n.pos[0], n.pos[1])); ctx.lineTo(app.mouse[0], app.mouse[1]); ctx.stroke(); ctx.setLineDash([]);
    }
  }
  if (app.box) {
    const [x0, y0, x1, y1] = app.box;
    ctx.setLineDash([4, 3]); ctx.lineWidth = 1; ctx.strokeStyle = "#2b6cb0";
    ctx.strokeRect(Math.min(x0, x1), Math.min(y0, y1), Math.abs(x1 - x0), Math.abs(y1 - y0)); ctx.setLineDash([]);
  }
}

function drawScaleBar() {
  const target = 120 / app.view.s; // metres in ~120 px
  const p = Math.pow(10, Math.floor(Math.log10(target)));
  const m = [1, 2, 5, 10].map((k) => k * p).filter((x) => x <= target).pop() || p;
  const w = m * app.view.s, x = 14, y = app.ch - 16;
  ctx.fillStyle = "rgba(255,255,255,0.8)"; ctx.fillRect(x - 6, y - 18, w + 60, 26);
  ctx.strokeStyle = "#000"; ctx.lineWidth = 2; ctx.beginPath();
  ctx.moveTo(x, y - 4); ctx.lineTo(x, y); ctx.lineTo(x + w, y); ctx.lineTo(x + w, y - 4); ctx.stroke();
  ctx.fillStyle = "#000"; ctx.font = "11px system-ui, sans-serif"; ctx.textBaseline = "alphabetic";
  ctx.fillText(m >= 1000 ? `${m / 1000} km` : `${+m.toPrecision(3)} m`, x + w + 6, y);
}

function moving() { return !!(app.pan || app.zooming); }

function blitCache(dpr) {
  // the cache's centre showed world (cx, cy) at scale s; place it for the current view
  const k = app.view.s / cache.s, [sx, sy] = toScreen(cache.cx, cache.cy);
  ctx.setTransform(1, 0, 0, 1, 0, 0);
  ctx.drawImage(cache.canvas, dpr * (sx - k * cache.w / 2), dpr * (sy - k * cache.h / 2),
    dpr * k * cache.w, dpr * k * cache.h);
  ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
}

function draw() {
  const t0 = performance.now();
  app.dirtyDraw = false;
  const dpr = window.devicePixelRatio || 1;
  ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
  ctx.clearRect(0, 0, app.cw, app.ch);
  if (app.drag && app.drag.moved) {
    drawDragFrame(dpr);
  } else if (moving() && cache.valid && app.lastFullMs > FAST_ABOVE_MS) {
    blitCache(dpr);
  } else {
    drawStatic(dpr);
    app.lastFullMs = performance.now() - t0;
    cache.canvas.width = canvas.width; cache.canvas.height = canvas.height;
    cache.canvas.getContext("2d").drawImage(canvas, 0, 0);
    Object.assign(cache, { valid: true, cx: app.view.cx, cy: app.view.cy, s: app.view.s,
      w: app.cw, h: app.ch });
  }
  if (app.readonly) drawRun();
  drawSelection();
  drawPolygonDraft();
  drawScaleBar();
  app.lastDrawMs = performance.now() - t0; app.drawCount += 1;
}

// While nodes are dragged, everything else is drawn once into a bitmap (at the drag's first
// frame, again only if the view changes); each frame copies it and draws the dragged nodes,
// their edges and labels on top: the cost follows the selection, not the graph.
const dragBase = { canvas: document.createElement("canvas"), view: null };

function sameView(a) {
  const v = app.view;
  return a && a.cx === v.cx && a.cy === v.cy && a.s === v.s && a.cw === app.cw && a.ch === app.ch
    && a.layer === app.layer && a.others === $("others").checked;
}

function drawDragFrame(dpr) {
  const d = app.drag;
  if (!d.nodes) {
    d.nodes = [...d.orig.keys()].map((k) => app.nodes.get(k)).filter(Boolean);
    for (const n of d.nodes) n.hide = true;
    d.segs = app.segs.filter((sg) => sg.a.hide || sg.b.hide);
  }
  if (!sameView(dragBase.view)) {
    app.hiding = true;
    try { drawStatic(dpr); } finally { app.hiding = false; }
    dragBase.canvas.width = canvas.width; dragBase.canvas.height = canvas.height;
    dragBase.canvas.getContext("2d").drawImage(canvas, 0, 0);
    dragBase.view = { ...app.view, cw: app.cw, ch: app.ch, layer: app.layer, others: $("others").checked };
  } else {
    ctx.setTransform(1, 0, 0, 1, 0, 0);
    ctx.drawImage(dragBase.canvas, 0, 0);
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
  }
  const here = d.nodes.filter((n) => n.layer === app.layer);
  if ($("others").checked) {
    drawSegments(true, 0.12, d.segs);
    drawNodes(d.nodes.filter((n) => n.layer !== app.layer), 0.15);
  }
  drawSegments(false, 0.9, d.segs);
  drawNodes(here, 1);
  drawLabels(here);
}

function endDrag(d) {
  for (const n of d.nodes || []) n.hide = false;
  dragBase.view = null;
}

function drawStatic(dpr) {
  app.staticDraws = (app.staticDraws || 0) + 1;
  drawPlans(dpr);
  const here = app.byLayer ? app.byLayer.get(app.layer) || [] : [];
  if ($("others").checked && app.byLayer) {
    for (const [l, ns] of app.byLayer) if (l !== app.layer) drawPolygons(ns, 0.25);
    drawSegments(true, 0.12);
    for (const [l, ns] of app.byLayer) if (l !== app.layer) drawNodes(ns, 0.15);
  }
  drawPolygons(here, 1);
  drawSegments(false, 0.9);
  drawNodes(here, 1);
  drawLabels(here);
}

// ----- hit testing ------------------------------------------------------------------------
function nodeAt(px, py) {
  let best = null, bd = HIT_PX * HIT_PX;
  for (const n of app.byLayer.get(app.layer) || []) {
    if (n.kind === "world") continue;
    const [x, y] = toScreen(n.pos[0], n.pos[1]);
    const d = (x - px) ** 2 + (y - py) ** 2;
    if (d <= bd) { bd = d; best = n; }
  }
  return best;
}

function edgeAt(px, py) {
  let best = null, bd = 5;
  for (const sg of app.segs) {
    if (sg.a.layer !== app.layer && sg.b.layer !== app.layer) continue;
    const [x0, y0] = toScreen(sg.a.pos[0], sg.a.pos[1]), [x1, y1] = toScreen(sg.b.pos[0], sg.b.pos[1]);
    const dx = x1 - x0, dy = y1 - y0, L = dx * dx + dy * dy || 1;
    const t = Math.max(0, Math.min(1, ((px - x0) * dx + (py - y0) * dy) / L));
    const d = Math.hypot(px - (x0 + t * dx), py - (y0 + t * dy));
    if (d < bd) { bd = d; best = sg; }
  }
  return best;
}

// ----- editing ----------------------------------------------------------------------------
async function edit(ops, what) {
  try {
    const p = await api("api/edit", { base_rev: app.rev, ops });
    applyPatch(p);
    status(what || "edited", "ok");
    return p;
  } catch (e) {
    status(e.message, "error");
    if (e.status === 409) await reload();
    return null;
  }
}

async function undoRedo(which) {
  try { applyPatch(await api(`api/${which}`, {})); status(which === "undo" ? "undone" : "redone", "ok"); }
  catch (e) { status(e.message, "error"); }
}

async function reload() {
  setGraph(await api("api/graph"));
}

async function addNodeAt(wx, wy) {
  const la = layerAttrs(app.layer);
  const op = { op: "add_node", kind: $("new-kind").value, pos: [wx, wy, layerZ(app.layer)] };
  if (la.floor) op.floor = la.floor;
  if (la.building) op.building = la.building;
  const p = await edit([op], "node added");
  const added = p && p.nodes.find((n) => !n.deleted && n.kind === op.kind && n.pos[0] === wx && n.pos[1] === wy);
  return added || null;
}

// ----- drawing a place's polygon: click the vertices, double-click (or click the first
// vertex) to close; the polygon replaces the node's (one undoable edit). Escape cancels.
function startPolygon(n) {
  if (!n || app.readonly) return;
  setTool("select");
  app.poly = { node: key(n.id), pts: [] };
  canvas.style.cursor = "crosshair";
  status(`polygon of ${n.label || n.id}: click the vertices, double-click to close (Escape cancels)`);
  redraw();
}

function cancelPolygon() { if (app.poly) { app.poly = null; canvas.style.cursor = "default"; status("polygon cancelled"); redraw(); } }

function polygonWkt(pts) {
  const ring = [...pts, pts[0]].map(([x, y]) => `${x.toFixed(3)} ${y.toFixed(3)}`).join(", ");
  return `POLYGON ((${ring}))`;
}

async function closePolygon() {
  const pl = app.poly, n = pl && app.nodes.get(pl.node);
  if (!pl) return;
  // a double-click also clicked twice: drop vertices within a few pixels of the one before
  const pts = pl.pts.filter((p, i) => i === 0 || Math.hypot(...sub(toScreen(...p), toScreen(...pl.pts[i - 1]))) > 3);
  if (pts.length < 3) { status("a polygon needs at least 3 vertices", "error"); return; }
  app.poly = null; canvas.style.cursor = "default";
  if (n) await edit([{ op: "set", ids: [n.id], attrs: { polygon: polygonWkt(pts) } }], `polygon of ${n.label || n.id} set (${pts.length} vertices)`);
  redraw();
}

function sub(a, b) { return [a[0] - b[0], a[1] - b[1]]; }

function polygonClick(px, py) {
  const pl = app.poly;
  if (pl.pts.length >= 3 && Math.hypot(...sub(toScreen(...pl.pts[0]), [px, py])) <= HIT_PX) { closePolygon(); return; }
  pl.pts.push(toWorld(px, py)); redraw();
}

function drawPolygonDraft() {
  const pl = app.poly; if (!pl) return;
  const pts = pl.pts.map((p) => toScreen(...p));
  ctx.strokeStyle = "#2b6cb0"; ctx.fillStyle = "rgba(43,108,176,0.15)"; ctx.lineWidth = 2;
  ctx.beginPath();
  pts.forEach(([x, y], i) => (i ? ctx.lineTo(x, y) : ctx.moveTo(x, y)));
  if (app.mouse && pts.length) ctx.lineTo(app.mouse[0], app.mouse[1]);
  if (pts.length >= 2) { ctx.closePath(); ctx.fill(); }
  ctx.setLineDash([5, 4]); ctx.stroke(); ctx.setLineDash([]);
  ctx.fillStyle = "#2b6cb0";
  for (const [x, y] of pts) ctx.fillRect(x - 3, y - 3, 6, 6);
}

function selectOnly(n) { app.sel = new Set(n ? [key(n.id)] : []); app.selEdge = null; showProps(); redraw(); }

canvas.addEventListener("mousedown", async (ev) => {
  const r = canvas.getBoundingClientRect(), px = ev.clientX - r.left, py = ev.clientY - r.top;
  if (ev.button !== 0) return;
  if (app.poly) { polygonClick(px, py); return; }
  const hit = nodeAt(px, py);
  if (!app.readonly && app.tool === "node" && !hit) { const [wx, wy] = toWorld(px, py); await addNodeAt(wx, wy); return; }
  if (!app.readonly && app.tool === "edge") {
    let target = hit;
    if (!target) { const [wx, wy] = toWorld(px, py); target = await addNodeAt(wx, wy); }
    if (!target) return;
    if (app.chain && app.chain !== key(target.id)) {
      const a = app.nodes.get(app.chain);
      if (a) await edit([{ op: "add_edge", source: a.id, target: target.id, kind: $("new-edge-kind").value }], "edge added");
    }
    app.chain = key(target.id); selectOnly(app.nodes.get(app.chain)); return;
  }
  if (hit) {
    const k = key(hit.id);
    if (ev.shiftKey) { app.sel.has(k) ? app.sel.delete(k) : app.sel.add(k); app.selEdge = null; showProps(); }
    else if (!app.sel.has(k)) selectOnly(hit);
    if (!app.readonly && app.sel.has(k)) {
      const orig = new Map([...app.sel].map((s) => [s, app.nodes.get(s).pos.slice()]));
      app.drag = { x: px, y: py, orig, moved: false };
    }
    redraw(); return;
  }
  if (ev.shiftKey) { app.box = [px, py, px, py]; return; }
  const e = edgeAt(px, py);
  if (e) { app.sel.clear(); app.selEdge = e.k; showProps(); redraw(); return; }
  app.pan = { x: px, y: py, cx: app.view.cx, cy: app.view.cy, moved: false };
});

canvas.addEventListener("mousemove", (ev) => {
  const r = canvas.getBoundingClientRect(), px = ev.clientX - r.left, py = ev.clientY - r.top;
  app.mouse = [px, py];
  if (app.drag) {
    const dx = (px - app.drag.x) / app.view.s, dy = -(py - app.drag.y) / app.view.s;
    if (Math.abs(px - app.drag.x) + Math.abs(py - app.drag.y) > 2) app.drag.moved = true;
    for (const [k, p] of app.drag.orig) { const n = app.nodes.get(k); n.pos = [p[0] + dx, p[1] + dy, p[2]]; }
    redraw();
  } else if (app.pan) {
    app.view.cx = app.pan.cx - (px - app.pan.x) / app.view.s;
    app.view.cy = app.pan.cy + (py - app.pan.y) / app.view.s;
    app.pan.moved = true; redraw();
  } else if (app.box) { app.box[2] = px; app.box[3] = py; redraw(); }
  else if (app.chain || app.poly) redraw();
});

canvas.addEventListener("dblclick", (ev) => { if (app.poly) { ev.preventDefault(); closePolygon(); } });

window.addEventListener("mouseup", async () => {
  if (app.drag) {
    const d = app.drag; app.drag = null;
    endDrag(d);
    if (d.moved) {
      const nodes = [...d.orig.keys()].map((k) => { const n = app.nodes.get(k); return { id: n.id, pos: n.pos.slice(0, 2) }; });
      const p = await edit([{ op: "move", nodes }], `moved ${nodes.length} node${nodes.length > 1 ? "s" : ""}`);
      if (!p) for (const [k, pos] of d.orig) { const n = app.nodes.get(k); if (n) n.pos = pos; }
      rebuild();
    }
  } else if (app.box) {
    const [x0, y0, x1, y1] = app.box; app.box = null;
    const lx = Math.min(x0, x1), hx = Math.max(x0, x1), ly = Math.min(y0, y1), hy = Math.max(y0, y1);
    for (const n of app.byLayer.get(app.layer) || []) {
      const [x, y] = toScreen(n.pos[0], n.pos[1]);
      if (x >= lx && x <= hx && y >= ly && y <= hy && n.kind !== "world") app.sel.add(key(n.id));
    }
    app.selEdge = null; showProps(); redraw();
  } else if (app.pan) {
    if (!app.pan.moved) { app.sel.clear(); app.selEdge = null; showProps(); }
    app.pan = null; redraw();
  }
});

canvas.addEventListener("wheel", (ev) => {
  ev.preventDefault();
  const r = canvas.getBoundingClientRect(), px = ev.clientX - r.left, py = ev.clientY - r.top;
  const [wx, wy] = toWorld(px, py);
  app.view.s *= Math.exp(-ev.deltaY * 0.0015);
  app.view.s = Math.min(Math.max(app.view.s, 1e-4), 1e4);
  const [nx, ny] = toWorld(px, py);
  app.view.cx += wx - nx; app.view.cy += wy - ny;
  clearTimeout(app.zooming); app.zooming = setTimeout(() => { app.zooming = null; redraw(); }, 180);
  redraw();
}, { passive: false });

function deleteSelection() {
  if (app.readonly) return;
  if (app.sel.size) {
    const ids = [...app.sel].map((k) => app.nodes.get(k).id);
    app.sel.clear(); edit([{ op: "delete_nodes", ids }], `deleted ${ids.length} node${ids.length > 1 ? "s" : ""}`);
  } else if (app.selEdge) {
    const e = app.edges.get(app.selEdge); app.selEdge = null;
    if (e) edit([{ op: "delete_edge", source: e.source, target: e.target, both: true }], "edge deleted");
  }
}

function setTool(t) {
  app.tool = t; app.chain = null; app.poly = null;
  for (const b of document.querySelectorAll("button.tool")) b.classList.toggle("active", b.dataset.tool === t);
  canvas.style.cursor = t === "select" ? "default" : "crosshair";
  redraw();
}

async function save() {
  try {
    const r = await api("api/save", {});
    status(r.unchanged ? `no changes: ${r.path} left as it was` : `saved ${r.path}` + (r.bak ? ` (previous kept as ${r.bak})` : ""), "ok");
    $("save").textContent = "Save";
  } catch (e) { status(e.message, "error"); }
}

document.addEventListener("keydown", (ev) => {
  const typing = ["INPUT", "SELECT", "TEXTAREA"].includes(document.activeElement.tagName);
  const mod = ev.ctrlKey || ev.metaKey;
  if (mod && ev.key.toLowerCase() === "s") { ev.preventDefault(); if (!app.readonly) save(); return; }
  if (typing) return;
  if (mod && ev.key.toLowerCase() === "z") { ev.preventDefault(); undoRedo(ev.shiftKey ? "redo" : "undo"); }
  else if (mod && ev.key.toLowerCase() === "y") { ev.preventDefault(); undoRedo("redo"); }
  else if (ev.key === "Delete" || ev.key === "Backspace") { ev.preventDefault(); deleteSelection(); }
  else if (ev.key === "Escape" && app.poly) cancelPolygon();
  else if (ev.key === "Escape") { app.chain = null; selectOnly(null); }
  else if (!app.readonly && ev.key === "p" && app.sel.size === 1) startPolygon(app.nodes.get([...app.sel][0]));
  else if (!app.readonly && ev.key === "s") setTool("select");
  else if (!app.readonly && ev.key === "n") setTool("node");
  else if (!app.readonly && ev.key === "e") setTool("edge");
  else if (app.readonly && ev.key === "ArrowRight") seek(app.frame + 1);
  else if (app.readonly && ev.key === "ArrowLeft") seek(app.frame - 1);
});

// ----- properties panel -------------------------------------------------------------------
function esc(s) { return String(s ?? "").replace(/[&<>"']/g, (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "'": "&#39;" }[c])); }

function field(name, label, value, type) {
  const ro = app.readonly ? " readonly" : "";
  return `<label><span>${label}</span><input name="${name}" value="${esc(value)}" type="${type || "text"}"${ro}></label>`;
}

function showProps() {
  const box = $("props");
  const sel = [...app.sel].map((k) => app.nodes.get(k)).filter(Boolean);
  if (app.selEdge && app.edges.has(app.selEdge)) {
    const e = app.edges.get(app.selEdge);
    const back = app.edges.has(ekey(e.target, e.source));
    box.innerHTML = `<p>edge <b>${esc(e.source)}</b> ${back ? "↔" : "→"} <b>${esc(e.target)}</b><br>kind ${esc(e.kind)}, length ${(+e.length).toFixed(2)} m</p>` +
      (app.readonly ? "" : `<button id="del-edge">Delete edge</button>`);
    if (!app.readonly) $("del-edge").onclick = deleteSelection;
    return;
  }
  if (!sel.length) { box.innerHTML = `<p class="hint">Click a node or an edge${app.readonly ? "" : "; shift-drag to box-select"}.</p>`; return; }
  const one = sel.length === 1 ? sel[0] : null;
  const kinds = (app.nodeKinds || []).map((k) => `<option${one && one.kind === k ? " selected" : ""}>${k}</option>`).join("");
  let html = one ? `<p>node <b>${esc(one.id)}</b> · ${esc(one.layer)}<br>x ${one.pos[0].toFixed(2)} m, y ${one.pos[1].toFixed(2)} m, z ${one.pos[2].toFixed(2)} m</p>`
    : `<p>${sel.length} nodes selected (empty fields stay as they are)</p>`;
  html += `<form id="props-form"><label><span>kind</span><select name="kind"${app.readonly ? " disabled" : ""}>${one ? "" : "<option value=''>(keep)</option>"}${kinds}</select></label>`;
  if (one) html += field("label", "label", one.label) + field("aliases", "aliases", (one.aliases || []).join(", "));
  html += field("category", "category", one ? one.category : "") + field("floor", "floor", one ? one.floor : "") + field("building", "building", one ? one.building : "");
  if (one) html += field("x", "x (m)", one.pos[0].toFixed(3), "number") + field("y", "y (m)", one.pos[1].toFixed(3), "number");
  if (!app.readonly) {
    html += `<button type="submit" id="apply">Apply</button> <button type="button" id="del-nodes">Delete</button>`;
    const conn = sel.find(isConnector);
    if (conn && sel.length > 1) html += ` <button type="button" id="connect" title="access edges from the ${esc(conn.category)} to the other selected nodes">Connect via ${esc(conn.category)}</button>`;
    if (sel.length > 1) html += ` <button type="button" id="join" title="path edges between the selected nodes in selection order">Join path</button>`;
  }
  html += `</form>`;
  if (one && one.has_polygon) html += `<p class="hint">has a polygon (${(one.rings || []).length} ring${(one.rings || []).length === 1 ? "" : "s"})</p>`;
  if (one && !app.readonly) {
    html += `<p><button type="button" id="draw-poly" title="click the vertices on the map, double-click to close (P; Escape cancels)">${one.has_polygon ? "Redraw polygon" : "Draw polygon"}</button>`
      + (one.has_polygon ? ` <button type="button" id="del-poly">Remove polygon</button>` : "") + `</p>`;
  }
  box.innerHTML = html;
  if (app.readonly) return;
  if ($("draw-poly")) $("draw-poly").onclick = () => startPolygon(one);
  if ($("del-poly")) $("del-poly").onclick = () => edit([{ op: "set", ids: [one.id], attrs: { polygon: null } }], "polygon removed");
  const form = $("props-form");
  form.onsubmit = (ev) => { ev.preventDefault(); applyProps(form, sel, one); };
  $("del-nodes").onclick = deleteSelection;
  const conn = sel.find(isConnector);
  if ($("connect")) $("connect").onclick = () => edit([{ op: "connect", connector: conn.id, nodes: sel.filter((n) => n !== conn).map((n) => n.id) }], "floors connected");
  if ($("join")) $("join").onclick = () => edit(sel.slice(1).map((n, i) => ({ op: "add_edge", source: sel[i].id, target: n.id, kind: "path" })), "path joined");
}

function applyProps(form, sel, one) {
  const f = new FormData(form), attrs = {};
  const val = (k) => (f.get(k) ?? "").toString().trim();
  if (one) {
    attrs.kind = val("kind");
    attrs.label = val("label") || null;
    attrs.aliases = val("aliases") ? val("aliases").split(",").map((s) => s.trim()).filter(Boolean) : null;
    for (const k of ["category", "floor", "building"]) attrs[k] = val(k) || null;
  } else {
    if (val("kind")) attrs.kind = val("kind");
    for (const k of ["category", "floor", "building"]) if (val(k)) attrs[k] = val(k);
  }
  const ops = [];
  if (Object.keys(attrs).length) ops.push({ op: "set", ids: sel.map((n) => n.id), attrs });
  if (one) {
    const x = parseFloat(val("x")), y = parseFloat(val("y"));
    if (Math.abs(x - one.pos[0]) > 5e-4 || Math.abs(y - one.pos[1]) > 5e-4) ops.push({ op: "move", nodes: [{ id: one.id, pos: [x, y] }] });
  }
  if (ops.length) edit(ops, "properties set");
}

// ----- search, validation, jumping --------------------------------------------------------
function jumpTo(layer, x, y, ids) {
  if (layer && app.layers.includes(layer)) { app.layer = layer; $("layer").value = layer; }
  app.view.cx = x; app.view.cy = y; app.view.s = Math.max(app.view.s, 4);
  app.sel = new Set((ids || []).map(key).filter((k) => app.nodes.has(k))); app.selEdge = null;
  showProps(); redraw();
}

$("search").addEventListener("input", () => {
  const q = $("search").value.trim().toLowerCase();
  const list = $("results"); list.innerHTML = "";
  $("results-box").hidden = !q;
  if (!q) return;
  let count = 0;
  for (const n of app.nodes.values()) {
    const names = [n.label || "", ...(n.aliases || [])];
    if (!names.some((s) => s.toLowerCase().includes(q)) && String(n.id) !== q) continue;
    const li = document.createElement("li");
    li.textContent = `${n.label || n.id} · ${n.kind} · ${n.layer}`;
    li.onclick = () => jumpTo(n.layer, n.pos[0], n.pos[1], [n.id]);
    list.appendChild(li);
    if (++count >= 50) break;
  }
  if (!count) list.innerHTML = "<li class='hint'>no match</li>";
});

async function validate() {
  status("validating…");
  try {
    const r = await api("api/validate");
    app.issues = r.issues;
    $("issues-box").hidden = false;
    const names = { unreachable: "places no route reaches", isolated: "isolated nodes", duplicate_label: "duplicate labels",
      crosses_wall: "edges crossing walls", one_ended_connector: "connectors with one end" };
    $("issue-counts").innerHTML = Object.keys(names).map((t) => `<div>${names[t]}: <b>${r.counts[t] || 0}</b>${t === "crosses_wall" && !r.walls_checked ? " (no wall mask)" : ""}</div>`).join("");
    const list = $("issues"); list.innerHTML = "";
    for (const is of r.issues) {
      const li = document.createElement("li");
      li.innerHTML = `<span class="issue-type">${esc(names[is.type] || is.type)}</span>: ${esc(is.message)}`;
      li.onclick = () => jumpTo(is.layer, is.at[0], is.at[1], is.nodes);
      list.appendChild(li);
    }
    status(r.issues.length ? `${r.issues.length} issue${r.issues.length > 1 ? "s" : ""} found` : "no issues", r.issues.length ? "" : "ok");
  } catch (e) { status(e.message, "error"); }
}

function legend() {
  const rows = Object.entries(KIND_COLOR).filter(([k]) => !["floor", "world"].includes(k))
    .map(([k, c]) => `<div><span class="swatch" style="background:${c}"></span>${k}</div>`);
  rows.push(`<div><span class="swatch" style="background:${EDGE_COLOR.path}"></span>path edge</div>`,
    `<div><span class="swatch" style="background:${EDGE_COLOR.access}"></span>access edge (dashed)</div>`,
    `<div><span class="swatch" style="background:${VERTICAL_COLOR}"></span>edge between floors</div>`,
    `<div><span class="swatch" style="background:rgba(0,0,0,0.15)"></span>other layers (faded)</div>`);
  if (app.readonly) rows.push(`<div><span class="swatch" style="background:#ff7f0e"></span>particles (area ∝ mass, tick: heading)</div>`,
    `<div><span class="swatch" style="background:#d62728"></span>estimate ✕</div>`, `<div><span class="swatch" style="background:#2ca02c"></span>ground truth ★</div>`);
  $("legend").innerHTML = rows.join("");
}

// ----- viewer -----------------------------------------------------------------------------
function drawRun() {
  const f = app.frames[app.frame]; if (!f) return;
  const ps = app.particles.get(app.frame);
  if (ps) {
    for (let i = 0; i < ps.nodes.length; i++) {
      const n = app.nodes.get(key(ps.nodes[i])); if (!n) continue;
      const on = n.layer === app.layer;
      const [x, y] = toScreen(n.pos[0], n.pos[1]), r = 2 + 40 * Math.sqrt(ps.mass[i]);
      ctx.globalAlpha = on ? 0.65 : 0.2;
      ctx.fillStyle = "#ff7f0e"; ctx.strokeStyle = "#8c4a00"; ctx.lineWidth = 0.8;
      ctx.beginPath(); ctx.arc(x, y, r, 0, 2 * Math.PI); ctx.fill(); ctx.stroke();
      const h = ps.heading[i], L = r + 4 + 8 * (ps.concentration[i] || 0);
      ctx.beginPath(); ctx.moveTo(x, y); ctx.lineTo(x + L * Math.cos(h), y - L * Math.sin(h)); ctx.stroke();
    }
    ctx.globalAlpha = 1;
  }
  const mark = (x, y, h, color, star) => {
    const [sx, sy] = toScreen(x, y);
    ctx.fillStyle = color; ctx.strokeStyle = "#000"; ctx.lineWidth = 1;
    ctx.beginPath();
    if (star) for (let i = 0; i < 10; i++) { const r = i % 2 ? 5 : 12, a = -Math.PI / 2 + i * Math.PI / 5; ctx.lineTo(sx + r * Math.cos(a), sy + r * Math.sin(a)); }
    else { ctx.moveTo(sx - 8, sy - 8); ctx.lineTo(sx + 8, sy + 8); ctx.moveTo(sx + 8, sy - 8); ctx.lineTo(sx - 8, sy + 8); }
    if (star) { ctx.closePath(); ctx.fill(); ctx.stroke(); } else { ctx.lineWidth = 4; ctx.strokeStyle = color; ctx.stroke(); }
    if (h !== null && h !== undefined) {
      ctx.lineWidth = 3; ctx.strokeStyle = color; ctx.beginPath(); ctx.moveTo(sx, sy);
      ctx.lineTo(sx + 26 * Math.cos(h), sy - 26 * Math.sin(h)); ctx.stroke();
    }
  };
  if (f.gt) { const g = app.nodes.get(key(f.gt.node)); if (g) mark(g.pos[0], g.pos[1], f.gt.heading, "#2ca02c", true); }
  const e = f.estimate;
  if (e && e.x !== null && e.x !== undefined) mark(e.x, e.y, e.heading, "#d62728", false);
}

function nodeName(id) { const n = app.nodes.get(key(id)); return n && n.label ? `${id} (${n.label})` : String(id); }

const CUES_FROM = { file: "read from the image by the sign pipeline during the run",
  rerun: "read from the image by the sign pipeline (re-run)",
  pipeline: "read from the image again by the sign pipeline (the particle file does not record them)" };

// A frame's cues: label, directions (most probable first); for an image, the text as read
// and the place it snapped to (a click jumps there).
function cueList(f) {
  const from = f.type === "image" ? `<p class="hint">${CUES_FROM[f.cues_from] || "the image's cues are unknown"}</p>` : "";
  if (!f.cues.length) return from + `<p class="hint">no cues${f.type === "image" && f.cues_from ? " found in the image" : ""}</p>`;
  return from + f.cues.map((c, i) => {
    const dirs = Object.entries(c.directions).sort((a, b) => b[1] - a[1]).map(([d, p]) => `${esc(d)} ${(+p).toFixed(2)}`).join(", ");
    const raw = c.raw && c.raw !== c.label ? ` <span class="hint">read “${esc(c.raw)}”</span>` : "";
    const place = c.place !== null && c.place !== undefined && app.nodes.has(key(c.place)) ? ` data-place="${i}"` : "";
    return `<div class="cue"${place}><b>${esc(c.label)}</b>${raw}: ${dirs}</div>`;
  }).join("");
}

function bindCues(f) {
  for (const el of document.querySelectorAll("#frame .cue[data-place]")) {
    const n = app.nodes.get(key(f.cues[+el.dataset.place].place));
    el.title = `place ${n.id}: click to show it`;
    el.onclick = () => { jumpTo(n.layer, n.pos[0], n.pos[1], [n.id]); };
  }
}

async function seek(k) {
  if (!app.frames.length) return;
  app.frame = Math.max(0, Math.min(app.frames.length - 1, k));
  $("slider").value = app.frame;
  const f = app.frames[app.frame];
  if (!app.particles.has(app.frame)) app.particles.set(app.frame, await api(`api/run/particles/${app.frame}`));
  if (app.follow !== false) { // the view follows the estimate
    const n = app.nodes.get(key(f.estimate.node));
    if (n) { app.layer = n.layer; $("layer").value = n.layer; app.view.cx = n.pos[0]; app.view.cy = n.pos[1]; }
  }
  const right = f.gt ? String(f.gt.node) === String(f.estimate.node) : null;
  const badges = [f.converged ? "<span class='badge conv'>converged</span>" : "", f.lost ? "<span class='badge lost'>lost</span>" : "",
    f.ignored ? "<span class='badge ign'>no usable cue</span>" : "", right === null ? "" : right ? "<span class='badge ok'>at ground truth</span>" : "<span class='badge bad'>not at ground truth</span>"].join("");
  const cues = cueList(f);
  const moves = f.moves.length ? `<p class="hint">${f.moves.length} motion event${f.moves.length > 1 ? "s" : ""} since the last sign</p>` : "";
  $("frame").innerHTML = `<p>sign ${app.frame + 1} of ${app.frames.length} · event ${f.event} (${esc(f.type)})${f.t !== null && f.t !== undefined ? ` · t ${(+f.t).toFixed(1)} s` : ""}</p>${badges}
    <p>estimate: node ${esc(nodeName(f.estimate.node))}, confidence ${(+f.estimate.confidence).toFixed(2)}<br>
    ${f.gt ? `ground truth: node ${esc(nodeName(f.gt.node))}` : "no ground truth"}</p>
    <h4>cues</h4>${cues}${f.unmatched.length ? `<p class="hint">unmatched: ${esc(f.unmatched.join(", "))}</p>` : ""}
    ${f.error ? `<p class="hint">${esc(f.error)}</p>` : ""}${moves}${f.image ? `<img alt="sign image" src="${f.image}">` : ""}`;
  bindCues(f);
  $("frame-label").textContent = `${app.frame + 1} / ${app.frames.length}`;
  drawChart(); redraw();
}

function drawChart() {
  const c = $("chart"), g = c.getContext("2d"), W = c.width, H = c.height, n = app.frames.length;
  g.clearRect(0, 0, W, H);
  const X = (i) => 6 + (W - 12) * (n > 1 ? i / (n - 1) : 0.5), Y = (v) => H - 6 - (H - 16) * v;
  g.strokeStyle = "#ddd"; g.beginPath(); g.moveTo(6, Y(0)); g.lineTo(W - 6, Y(0)); g.moveTo(6, Y(1)); g.lineTo(W - 6, Y(1)); g.stroke();
  g.strokeStyle = "#2b6cb0"; g.lineWidth = 1.5; g.beginPath();
  app.frames.forEach((f, i) => { const y = Y(+f.estimate.confidence || 0); i ? g.lineTo(X(i), y) : g.moveTo(X(i), y); }); g.stroke();
  app.frames.forEach((f, i) => {
    g.fillStyle = f.lost ? "#d62728" : f.converged ? "#2ca02c" : "#2b6cb0";
    g.beginPath(); g.arc(X(i), Y(+f.estimate.confidence || 0), 3, 0, 2 * Math.PI); g.fill();
  });
  g.strokeStyle = "#000"; g.lineWidth = 1; g.beginPath(); g.moveTo(X(app.frame), 2); g.lineTo(X(app.frame), H - 2); g.stroke();
  g.fillStyle = "#555"; g.font = "10px system-ui"; g.fillText("confidence 1", 8, 10);
}

async function setupViewer() {
  const run = await api("api/run");
  app.frames = run.frames;
  $("slider").max = Math.max(0, app.frames.length - 1);
  $("slider").oninput = () => seek(+$("slider").value);
  $("prev").onclick = () => seek(app.frame - 1);
  $("next").onclick = () => seek(app.frame + 1);
  const stop = () => { clearInterval(app.playing); app.playing = null; $("play").textContent = "Play"; };
  $("play").onclick = () => {
    if (app.playing) { stop(); return; }
    if (app.frame >= app.frames.length - 1) seek(0);
    $("play").textContent = "Pause";
    app.playing = setInterval(() => {
      seek(app.frame + 1);
      if (app.frame >= app.frames.length - 1) stop();
    }, 800);
  };
  $("chart").onclick = (ev) => { const r = $("chart").getBoundingClientRect(); seek(Math.round((ev.clientX - r.left - 6) / (r.width - 12) * (app.frames.length - 1))); };
  if (run.warnings.length) status(run.warnings.join(" "), "error");
  else status(`${app.frames.length} signs; particles: ${run.particles_source === "file" ? "as recorded" : run.particles_source === "rerun" ? "re-run (matches the results)" : "none"}`, "ok");
  if (!app.frames.length) return;
  const first = app.nodes.get(key(app.frames[0].estimate.node));
  if (first) { app.layer = first.layer; $("layer").value = first.layer; fit(app.byLayer.get(first.layer) || []); }
  await seek(0);
}

// ----- start ------------------------------------------------------------------------------
async function main() {
  const t0 = performance.now();
  resize();
  new ResizeObserver(resize).observe(canvas); // also when the toolbar or side panel changes size
  const g = await api("api/graph");
  document.title = g.title; $("title").textContent = g.title;
  document.body.classList.toggle("readonly", g.readonly);
  $("new-kind").innerHTML = ["intersection", "terminal", "place", "portal"].map((k) => `<option>${k}</option>`).join("");
  setGraph(g);
  const here = app.byLayer.get(app.layer) || [];
  fit(here.length ? here : [...app.nodes.values()]);
  legend();
  $("layer").onchange = () => { app.layer = $("layer").value; app.chain = null; redraw(); };
  $("others").onchange = redraw;
  for (const b of document.querySelectorAll("button.tool")) b.onclick = () => setTool(b.dataset.tool);
  $("undo").onclick = () => undoRedo("undo");
  $("redo").onclick = () => undoRedo("redo");
  $("save").onclick = save;
  $("validate").onclick = validate;
  setTool("select");
  if (g.notes.length) status(g.notes.join(" · "));
  else status(`${app.nodes.size} nodes, ${app.edges.size} edges`, "ok");
  if (g.readonly) await setupViewer();
  draw();
  app.loadMs = performance.now() - t0;
  app.ready = true;
}

main().catch((e) => { status(`cannot load: ${e.message}`, "error"); app.error = e.message; });
