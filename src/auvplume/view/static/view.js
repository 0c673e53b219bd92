// auvplume view: the page. Plain JavaScript, SVG and canvas; everything comes over /ws.
// The state is a fold of the server's events (state.py documents them); rendering reads it.
"use strict";

const SVGNS = "http://www.w3.org/2000/svg";
const GRADIANS = 400;
const SONAR_RADIUS_PX = 200;
let hello = { mode: "live", flags: [], app_suffixes: [], mount: {}, survey_width: 40 };
let S = freshState();
let allEvents = [];          // log mode: every event, for the slider
let dirty = true;

function freshState() {
  return {
    t0: null, tLast: null, nav: null, track: [], pah: [], detections: [], clusters: null, confirmed: null,
    survey: null, sample: null, probmap: null, mode: null, flags: {}, modeHistory: [],
    nodes: {}, surveys: {}, samples: {},   // a fleet's vehicles (NODE_REPORT) and their waypoints, by vehicle
    apps: {}, appcasts: {}, bad: [], sonar: {}, sonarPrefix: null, lastPing: null,
  };
}

// ---------------------------------------------------------------------------------- events

function apply(ev) {
  if (typeof ev !== "object" || ev === null) return;
  const t = Number(ev.t);
  if (Number.isFinite(t)) {
    if (S.t0 === null || t < S.t0) S.t0 = t;
    if (S.tLast === null || t > S.tLast) S.tLast = t;
  }
  try {
    switch (ev.k) {
      case "nav": S.nav = ev; S.track.push([ev.x, ev.y]); break;
      case "pah": S.pah.push(ev); break;
      case "clusters":
        S.clusters = ev;
        for (const c of ev.list) S.detections.push({ x: c[0], y: c[1], r: c[2], t: t });
        break;
      case "confirmed": S.confirmed = ev; break;
      case "survey": S.survey = ev; S.surveys[vehicleOf(ev.src)] = ev; break;
      case "sample": S.sample = ev; S.samples[vehicleOf(ev.src)] = ev; break;
      case "node": {
        const node = S.nodes[ev.name] || (S.nodes[ev.name] = { track: [] });
        node.last = ev; node.track.push([ev.x, ev.y]);
        break;
      }
      case "probmap": S.probmap = ev; break;
      case "ping": addBeam(ev); break;
      case "appcast": S.appcasts[ev.proc] = ev; break;
      case "bad": S.bad.push(ev); if (S.bad.length > 200) S.bad.shift(); break;
      case "var": applyVar(ev); break;
    }
  } catch (err) {
    S.bad.push({ t: t, name: String(ev.k), value: JSON.stringify(ev).slice(0, 200), error: "page: " + err });
  }
  dirty = true;
}

// "pSurveyPlanner@alpha" (another community's mail, on a shoreside) -> "alpha"; "" for our own
function vehicleOf(src) {
  const at = String(src || "").lastIndexOf("@");
  return at < 0 ? "" : String(src).slice(at + 1);
}

const NODE_COLOURS = ["#d4a000", "#1e90ff", "#ff7f00", "#2e8b57", "#c71585", "#6a5acd", "#b22222", "#008b8b"];

function applyVar(ev) {
  if (ev.name === "MODE") {
    S.mode = ev.value;
    const last = S.modeHistory[S.modeHistory.length - 1];
    if (!last || last.value !== ev.value) S.modeHistory.push({ t: ev.t, value: ev.value });
    return;
  }
  if (hello.flags.includes(ev.name)) {
    const h = S.flags[ev.name] || (S.flags[ev.name] = []);
    const last = h[h.length - 1];
    if (!last || last.value !== ev.value) h.push({ t: ev.t, value: ev.value });
    return;
  }
  const suffix = hello.app_suffixes.find((s) => ev.name.endsWith(s));
  if (suffix) {
    const group = ev.name.slice(0, ev.name.length - suffix.length) || "(no prefix)";
    (S.apps[group] || (S.apps[group] = {}))[ev.name] = ev;
  }
}

function addBeam(ev) {
  const raw = atob(ev.bins);
  const data = new Uint8Array(raw.length);
  for (let i = 0; i < raw.length; i++) data[i] = raw.charCodeAt(i);
  const sonar = S.sonar[ev.prefix] || (S.sonar[ev.prefix] = { polar: new Array(GRADIANS), pings: {} });
  const beam = { data: data, range: ev.range, t: ev.t, bearing: ev.bearing };
  const half = Math.floor((ev.step - 1) / 2);
  for (let j = -half; j < ev.step - half; j++) sonar.polar[(ev.bearing + j + GRADIANS) % GRADIANS] = beam;
  sonar.pings[ev.bearing] = beam;
  S.sonarPrefix = ev.prefix;
  S.lastPing = ev;
}

// ---------------------------------------------------------------------------------- helpers

function el(tag, attrs, text) {
  const node = document.createElementNS(SVGNS, tag);
  for (const k in attrs || {}) node.setAttribute(k, attrs[k]);
  if (text !== undefined) node.textContent = text;
  return node;
}

function html(tag, cls, text) {
  const node = document.createElement(tag);
  if (cls) node.className = cls;
  if (text !== undefined) node.textContent = text;
  return node;
}

function show(id, visible) { document.getElementById(id).hidden = !visible; }

const VIRIDIS = [[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]];
function viridis(f) {
  f = Math.min(1, Math.max(0, Number.isFinite(f) ? f : 0)) * (VIRIDIS.length - 1);
  const i = Math.min(VIRIDIS.length - 2, Math.floor(f)), u = f - i;
  const c = VIRIDIS[i].map((a, k) => Math.round(a + (VIRIDIS[i + 1][k] - a) * u));
  return `rgb(${c[0]},${c[1]},${c[2]})`;
}

function relTime(t) { return S.t0 === null ? 0 : t - S.t0; }
function fmtTime(seconds) {
  const s = Math.max(0, Math.round(seconds));
  return `${Math.floor(s / 60)}:${String(s % 60).padStart(2, "0")}`;
}
// The one boolean rule (auvplume.formats.parse_bool; tests/test_formats.py holds the two alike):
// these words in any case, or a number, true above 0; anything else is no boolean (null).
const TRUE_WORDS = ["true", "yes", "on"], FALSE_WORDS = ["false", "no", "off"];
function parseBool(value) {
  const word = String(value).trim().toLowerCase();
  if (TRUE_WORDS.includes(word) || FALSE_WORDS.includes(word)) return TRUE_WORDS.includes(word);
  const number = Number(word);
  return word !== "" && Number.isFinite(number) ? number > 0 : null;
}
function isOn(value) { return value !== "" && parseBool(value) !== false; }   // a flag set, or a text shown
function niceLength(target) {
  const p = Math.pow(10, Math.floor(Math.log10(target)));
  for (const m of [1, 2, 5, 10]) if (m * p >= target) return m * p;
  return 10 * p;
}

// ---------------------------------------------------------------------------------- sonar

const sonarCanvas = document.getElementById("sonar-image");
const sonarCtx = sonarCanvas.getContext("2d");
const SONAR_SIZE = sonarCanvas.width;
const pixBearing = new Int16Array(SONAR_SIZE * SONAR_SIZE);
const pixRadius = new Float32Array(SONAR_SIZE * SONAR_SIZE);
(function () {
  const c = SONAR_SIZE / 2;
  for (let py = 0; py < SONAR_SIZE; py++) {
    for (let px = 0; px < SONAR_SIZE; px++) {
      const dx = px + 0.5 - c, dy = py + 0.5 - c, r = Math.hypot(dx, dy) / SONAR_RADIUS_PX;
      const i = py * SONAR_SIZE + px;
      pixRadius[i] = r;
      const deg = (Math.atan2(dx, -dy) * 180 / Math.PI + 360) % 360;
      pixBearing[i] = r > 1 ? -1 : Math.round(deg / 0.9) % GRADIANS;
    }
  }
})();
const SONAR_LUT = (function () {
  const stops = [[0, 0, 0, 0], [64, 10, 20, 120], [128, 0, 160, 220], [200, 250, 230, 40], [255, 255, 255, 255]];
  const lut = new Uint8Array(256 * 3);
  for (let v = 0; v < 256; v++) {
    let k = 0;
    while (k < stops.length - 2 && v > stops[k + 1][0]) k++;
    const a = stops[k], b = stops[k + 1], u = (v - a[0]) / (b[0] - a[0]);
    for (let ch = 0; ch < 3; ch++) lut[v * 3 + ch] = Math.round(a[ch + 1] + (b[ch + 1] - a[ch + 1]) * u);
  }
  return lut;
})();

function renderSonar() {
  const sonar = S.sonar[S.sonarPrefix];
  const overlay = document.getElementById("sonar-overlay");
  overlay.replaceChildren();
  const box = document.getElementById("sonar");
  show("sonar-empty", !sonar);
  if (!sonar) {
    sonarCtx.clearRect(0, 0, SONAR_SIZE, SONAR_SIZE);
    box.dataset.beams = "0";
    document.getElementById("sonar-info").textContent = "";
    return;
  }
  const range = S.lastPing.range;
  const image = sonarCtx.createImageData(SONAR_SIZE, SONAR_SIZE);
  const px = image.data;
  for (let i = 0; i < pixBearing.length; i++) {
    const a = pixBearing[i];
    if (a < 0) continue;
    const beam = sonar.polar[a];
    px[i * 4 + 3] = 255;
    if (!beam) { px[i * 4] = px[i * 4 + 1] = px[i * 4 + 2] = 18; continue; }
    const bin = Math.floor(pixRadius[i] * range / beam.range * beam.data.length);
    if (bin >= beam.data.length) continue;
    const v = beam.data[bin] * 3;
    px[i * 4] = SONAR_LUT[v]; px[i * 4 + 1] = SONAR_LUT[v + 1]; px[i * 4 + 2] = SONAR_LUT[v + 2];
  }
  sonarCtx.putImageData(image, 0, 0);
  const beams = Object.keys(sonar.pings).length;
  box.dataset.beams = String(beams);
  box.dataset.range = String(range);
  // range rings, the bow, the last beam
  for (let k = 1; k <= 4; k++) {
    const r = SONAR_RADIUS_PX * k / 4;
    overlay.append(el("circle", { class: "ring", r: r, cx: 0, cy: 0 }));
    overlay.append(el("text", { class: "ring-label", x: 3, y: -r + 11 }, `${(range * k / 4).toFixed(range < 20 ? 1 : 0)} m`));
  }
  overlay.append(el("path", { class: "bow", d: `M0,${-SONAR_RADIUS_PX - 8} l-5,8 h10 z` }));
  const th = S.lastPing.bearing * 0.9 * Math.PI / 180;
  overlay.append(el("line", { class: "beam", x1: 0, y1: 0, x2: SONAR_RADIUS_PX * Math.sin(th), y2: -SONAR_RADIUS_PX * Math.cos(th) }));
  // the latest sweep's clusters, from the local frame into the vehicle's
  let nClusters = 0;
  if (S.clusters && S.clusters.pose) {
    const [vx, vy, heading] = S.clusters.pose, h = heading * Math.PI / 180;
    const fwd = [Math.sin(h), Math.cos(h)], stbd = [Math.cos(h), -Math.sin(h)];
    const m = hello.mount;
    const sx = vx + m.offset_x * fwd[0] + m.offset_y * stbd[0], sy = vy + m.offset_x * fwd[1] + m.offset_y * stbd[1];
    const scale = SONAR_RADIUS_PX / range;
    for (const [cx, cy, cr] of S.clusters.list) {
      const dx = cx - sx, dy = cy - sy;
      const f = dx * fwd[0] + dy * fwd[1], s = dx * stbd[0] + dy * stbd[1];
      overlay.append(el("circle", { class: "cluster", cx: s * scale, cy: -f * scale, r: Math.max(3, cr * scale) }));
      nClusters++;
    }
  }
  document.getElementById("sonar-info").textContent =
    `${S.sonarPrefix === "(none)" ? "PING_DATA" : S.sonarPrefix + "_PING_DATA"}: ${beams} beams, range ${range} m, ` +
    `bow up — ${S.clusters ? nClusters + " cluster(s) in the latest sweep" : "no sweep processed yet"}`;
}

// ---------------------------------------------------------------------------------- map

const map = document.getElementById("map");
let mapView = null;          // {x, y, w, h} in svg units (x east, y = -north); null = fit
let layerCounts = {};

function contentBounds() {
  const xs = [], ys = [];
  const add = (x, y, r) => { xs.push(x - (r || 0), x + (r || 0)); ys.push(y - (r || 0), y + (r || 0)); };
  for (const [x, y] of S.track) add(x, y);
  for (const node of Object.values(S.nodes)) for (const [x, y] of node.track) add(x, y);
  for (const d of S.detections) add(d.x, d.y, d.r);
  if (S.confirmed) for (const [x, y, r] of S.confirmed.list) add(x, y, r);
  const half = hello.survey_width / 2;
  for (const survey of Object.values(S.surveys)) for (const [x, y] of survey.points) add(x, y, half);
  for (const sample of Object.values(S.samples)) for (const [x, y] of sample.points) add(x, y);
  if (S.probmap) for (const [x, y] of S.probmap.cells) add(x, y, S.probmap.cell / 2);
  if (!xs.length) return null;
  const x0 = Math.min(...xs), x1 = Math.max(...xs), y0 = Math.min(...ys), y1 = Math.max(...ys);
  const w = Math.max(60, x1 - x0), h = Math.max(60, y1 - y0), pad = 0.06 * Math.max(w, h);
  return { x: (x0 + x1) / 2 - w / 2 - pad, y: -((y0 + y1) / 2 + h / 2 + pad), w: w + 2 * pad, h: h + 2 * pad };
}

function metresPerPixel(view) {
  return Math.max(view.w / (map.clientWidth || 1), view.h / (map.clientHeight || 1));
}

function rebuild(layerId, key, build) {
  if (layerCounts[layerId] === key) return;
  layerCounts[layerId] = key;
  const layer = document.getElementById(layerId);
  layer.replaceChildren();
  build(layer);
}

function renderMap() {
  const content = contentBounds();
  show("map-empty", !content);
  const view = mapView || content || { x: -50, y: -50, w: 100, h: 100 };
  map.setAttribute("viewBox", `${view.x} ${view.y} ${view.w} ${view.h}`);
  const mpp = metresPerPixel(view);
  rebuild("layer-probmap", S.probmap, (layer) => {
    if (!S.probmap || !S.probmap.cells.length) return;
    const c = S.probmap.cell;
    // a likelihood relative to the best cell spans decades: its square root shows the slopes
    const shade = S.probmap.value === "probability" ? (p) => p : Math.sqrt;
    for (const [x, y, p] of S.probmap.cells) {
      const f = shade(p);
      layer.append(el("rect", { x: x - c / 2, y: -y - c / 2, width: c, height: c, fill: viridis(f), opacity: 0.15 + 0.5 * f, "data-p": p }));
    }
  });
  const pahKey = `${S.pah.length}:${Math.floor(Date.now() / 1000)}`;
  rebuild("layer-pah", S.pah.length < 50 ? S.pah.length : pahKey, (layer) => {
    if (!S.pah.length) return;
    const values = S.pah.map((r) => r.v).sort((a, b) => a - b);
    const lo = values[Math.floor(0.05 * (values.length - 1))], hi = values[Math.floor(0.995 * (values.length - 1))];
    for (const r of S.pah)
      layer.append(el("circle", { class: "pah", cx: r.x, cy: -r.y, r: 0.5, fill: viridis((r.v - lo) / Math.max(hi - lo, 1e-9)) }));
  });
  document.getElementById("track").setAttribute("points", S.track.map(([x, y]) => `${x},${-y}`).join(" "));
  rebuild("layer-detections", S.detections.length, (layer) => {
    for (const d of S.detections)
      layer.append(el("circle", { class: "detection", cx: d.x, cy: -d.y, r: Math.max(d.r, 0.3), "data-x": d.x, "data-y": d.y }));
  });
  rebuild("layer-confirmed", S.confirmed, (layer) => {
    if (S.confirmed) for (const [x, y, r] of S.confirmed.list)
      layer.append(el("circle", { class: "confirmed", cx: x, cy: -y, r: Math.max(r, 0.5), "data-x": x, "data-y": y }));
  });
  const marker = 6 * mpp;
  const survey = document.getElementById("layer-survey");
  survey.replaceChildren();
  for (const [who, ev] of Object.entries(S.surveys)) ev.points.forEach(([x, y], i) => {
    const half = hello.survey_width / 2;
    survey.append(el("rect", { class: "survey-area", x: x - half, y: -y - half, width: 2 * half, height: 2 * half }));
    survey.append(el("circle", { class: "survey-waypoint", cx: x, cy: -y, r: marker, "data-x": x, "data-y": y }));
    survey.append(el("text", { x: x + marker * 1.5, y: -y - marker, "font-size": 12 * mpp }, `survey ${i + 1}${who ? " (" + who + ")" : ""}`));
  });
  const sample = document.getElementById("layer-sample");
  sample.replaceChildren();
  for (const [who, ev] of Object.entries(S.samples)) {
    if (!ev.points.length) continue;
    const [x, y] = ev.points[0], a = 1.6 * marker;
    sample.append(el("path", { class: "sample-waypoint", d: `M${x - a},${-y - a}L${x + a},${-y + a}M${x - a},${-y + a}L${x + a},${-y - a}`, "data-x": x, "data-y": y }));
    sample.append(el("text", { x: x + a * 1.3, y: -y + a, "font-size": 12 * mpp, fill: "#0a9d3a" }, who ? `sample (${who})` : "sample"));
  }
  const nodes = document.getElementById("layer-nodes");
  nodes.replaceChildren();
  Object.keys(S.nodes).sort().forEach((name, i) => {
    const node = S.nodes[name], last = node.last, colour = NODE_COLOURS[i % NODE_COLOURS.length], L = 12 * mpp;
    nodes.append(el("polyline", { class: "node-track", stroke: colour, points: node.track.map(([x, y]) => `${x},${-y}`).join(" ") }));
    nodes.append(el("path", { class: "node", fill: colour, "data-name": name, d: `M0,${-L} L${L * 0.45},${L * 0.6} L${-L * 0.45},${L * 0.6} Z`,
      transform: `translate(${last.x},${-last.y}) rotate(${last.h})` }));
    nodes.append(el("text", { class: "node-label", x: last.x + L, y: -last.y - L, "font-size": 12 * mpp, fill: colour },
      `${name} ${last.mode.replace(/^MODE@/, "")}`));
  });
  const vehicle = document.getElementById("layer-vehicle");
  vehicle.replaceChildren();
  if (S.nav) {
    const L = 14 * mpp;
    vehicle.append(el("path", { class: "vehicle", d: `M0,${-L} L${L * 0.45},${L * 0.6} L${-L * 0.45},${L * 0.6} Z`,
      transform: `translate(${S.nav.x},${-S.nav.y}) rotate(${S.nav.h})` }));
  }
  const barMetres = niceLength(110 * mpp);
  const bar = document.getElementById("scale-bar");
  bar.firstElementChild.style.width = `${barMetres / mpp}px`;
  bar.lastElementChild.textContent = `${barMetres} m`;
  renderLegend();
}

function renderLegend() {
  const legend = document.getElementById("map-legend");
  legend.replaceChildren();
  const item = (colour, text) => {
    const li = html("li");
    const sw = html("span", "swatch"); sw.style.background = colour;
    li.append(sw, document.createTextNode(text));
    legend.append(li);
  };
  item("#555", S.track.length ? `track (${S.track.length} fixes)` : "track: no NAV_X/NAV_Y yet");
  const names = Object.keys(S.nodes).sort();
  if (names.length) item(NODE_COLOURS[0], `vehicles (NODE_REPORT): ` +
    names.map((n) => `${n} ${S.nodes[n].last.mode.replace(/^MODE@/, "")}`).join(", "));
  item("#e0301e", S.detections.length ? `detections (${S.detections.length})` : "detections: none yet");
  if (S.confirmed) item("#8b0000", `confirmed plumes (${S.confirmed.list.length})`);
  item("#0078c8", S.survey ? `survey waypoints (${S.survey.points.length}, from ${S.survey.src || "?"})` : "survey waypoints: none yet");
  item("#0a9d3a", S.sample ? `sample waypoint ${S.sample.points[0].map((v) => v.toFixed(1)).join(", ")}` : "sample waypoint: none yet");
  item(viridis(0.7), S.pah.length ? `PAH readings (${S.pah.length}, low→high)` : "PAH readings: none yet");
  if (S.probmap && S.probmap.error) item("#999", `probability map: ${S.probmap.error}`);
  else item(viridis(1), S.probmap ? `pProbMapper's map: ${S.probmap.value.replace("_", " ")} (${S.probmap.cells.length} cells)`
    : "pProbMapper's map: not saved yet");
}

map.addEventListener("wheel", (e) => {
  e.preventDefault();
  const view = mapView || contentBounds();
  if (!view) return;
  const p = map.createSVGPoint(); p.x = e.clientX; p.y = e.clientY;
  const at = p.matrixTransform(map.getScreenCTM().inverse());
  const f = e.deltaY > 0 ? 1.25 : 0.8;
  mapView = { x: at.x - (at.x - view.x) * f, y: at.y - (at.y - view.y) * f, w: view.w * f, h: view.h * f };
  dirty = true;
}, { passive: false });
let drag = null;
map.addEventListener("mousedown", (e) => { const v = mapView || contentBounds(); if (v) drag = { x: e.clientX, y: e.clientY, view: v }; });
window.addEventListener("mouseup", () => { drag = null; });
window.addEventListener("mousemove", (e) => {
  if (!drag) return;
  const mpp = metresPerPixel(drag.view);
  mapView = { ...drag.view, x: drag.view.x - (e.clientX - drag.x) * mpp, y: drag.view.y - (e.clientY - drag.y) * mpp };
  dirty = true;
});
map.addEventListener("dblclick", () => { mapView = null; dirty = true; });

// ---------------------------------------------------------------------------------- mission

const PHASE_COLOURS = { SEARCH: "#8fb8e8", SURVEY: "#f2b36b", SAMPLE: "#8fd19e", RETURN: "#e89090", LOITER: "#c9c9c9" };
function modeColour(mode) {
  const phase = mode.split(":").find((p) => PHASE_COLOURS[p.trim()]);
  if (phase) return PHASE_COLOURS[phase.trim()];
  const hue = [...mode].reduce((a, c) => (a * 31 + c.charCodeAt(0)) % 360, 7);
  return `hsl(${hue},35%,80%)`;
}

function renderTimeline(now) {
  const svg = document.getElementById("timeline");
  svg.replaceChildren();
  const names = hello.flags.filter((f) => S.flags[f]);
  const rows = (S.modeHistory.length ? 1 : 0) + names.length;
  show("timeline-empty", rows === 0);
  if (!rows) { svg.setAttribute("height", 0); return; }
  const width = svg.clientWidth || 1000, left = 230, right = 10, rowH = 15, top = 4;
  const height = top + rows * rowH + 22;
  svg.setAttribute("height", height);
  const t0 = S.t0, t1 = Math.max(now, t0 + 1);
  const X = (t) => left + (width - left - right) * (t - t0) / (t1 - t0);
  let row = 0;
  const segments = (history, draw) => history.forEach((h, i) => {
    const end = i + 1 < history.length ? history[i + 1].t : now;
    if (h.t <= now) draw(h, X(h.t), Math.max(0, X(Math.min(end, now)) - X(h.t)));
  });
  if (S.modeHistory.length) {
    const y = top + row * rowH;
    svg.append(el("text", { class: "name", x: 4, y: y + 11 }, "MODE"));
    segments(S.modeHistory, (h, x, w) => {
      const g = el("g");
      g.append(el("rect", { class: "mode-seg", x: x, y: y, width: w, height: rowH - 2, fill: modeColour(h.value) }));
      const label = h.value.split(":").pop();
      if (w > label.length * 6.5) g.append(el("text", { x: x + 2, y: y + 11 }, label));
      g.append(el("title", {}, `${fmtTime(relTime(h.t))} MODE = ${h.value}`));
      svg.append(g);
    });
    row++;
  }
  for (const name of names) {
    const y = top + row * rowH;
    svg.append(el("text", { class: "name", x: 4, y: y + 11 }, name));
    segments(S.flags[name], (h, x, w) => {
      if (!isOn(h.value)) return;
      const plain = parseBool(h.value) === true;
      const g = el("g");
      g.append(el("rect", { class: plain ? "on" : "value", x: x, y: y + 2, width: Math.max(w, 1.5), height: rowH - 5 }));
      if (!plain && w > h.value.length * 6.5) g.append(el("text", { x: x + 2, y: y + 11, fill: "#fff" }, h.value));
      g.append(el("title", {}, `${fmtTime(relTime(h.t))} ${name} = ${h.value}`));
      svg.append(g);
    });
    row++;
  }
  const axisY = top + rows * rowH + 2;
  svg.append(el("line", { x1: left, x2: width - right, y1: axisY, y2: axisY, stroke: "#999" }));
  const step = Math.max(1, niceLength((t1 - t0) / 8));
  for (let t = 0; t <= t1 - t0; t += step) {
    svg.append(el("line", { x1: X(t0 + t), x2: X(t0 + t), y1: axisY, y2: axisY + 4, stroke: "#999" }));
    svg.append(el("text", { x: X(t0 + t) - 10, y: axisY + 16, fill: "#556" }, fmtTime(t)));
  }
  svg.append(el("line", { class: "now", x1: X(now), x2: X(now), y1: top, y2: axisY }));
}

function camelToPrefix(proc) {
  return proc.replace(/^[a-z]+/, "").replace(/([a-z0-9])([A-Z])/g, "$1_$2").toUpperCase();
}

function renderApps(now) {
  const box = document.getElementById("apps");
  box.replaceChildren();
  const groups = Object.keys(S.apps).sort();
  const casts = Object.keys(S.appcasts).sort();
  show("apps-empty", !groups.length && !casts.length);
  const cards = {};
  const card = (title) => {
    const div = html("div", "app");
    div.append(html("h4", "", title));
    box.append(div);
    return div;
  };
  for (const g of groups) {
    const div = cards[g] = card(g);
    div.dataset.group = g;
    const table = html("table");
    for (const name of Object.keys(S.apps[g]).sort()) {
      const v = S.apps[g][name];
      const tr = html("tr");
      // the apps' statuses are GOOD or an error's NAME; free text (a simulator's) is not an error
      const bad = (name.endsWith("_STATUS_STRING") && v.value !== "GOOD" && /^[A-Z_]+$/.test(v.value)) ||
        (name.endsWith("_LAST_ERROR") && v.value !== "" && v.value !== "None");
      tr.append(html("td", "var-name", name), html("td", bad ? "warn" : "", v.value));
      table.append(tr);
    }
    div.append(table);
  }
  for (const proc of casts) {
    const c = S.appcasts[proc];
    const div = cards[camelToPrefix(proc)] || card(proc);
    div.dataset.proc = proc;
    const head = html("div", c.run_warning_total ? "warn" : "",
      `appcast ${proc}${c.node ? " @ " + c.node : ""} (iter ${c.iter}, posted at ${fmtTime(relTime(c.t))}): ` +
      `${c.config_warnings.length} config / ${c.run_warning_total} run warnings`);
    head.classList.add("appcast-head");
    div.append(head);
    // apps post appcasts only when asked: over a log the last one may be from long before
    const age = now - c.t;
    if (hello.mode === "log" && age > hello.stale_appcast_s)
      div.append(html("div", "appcast-age", `posted ${fmtTime(age)} before ${fmtTime(relTime(now))}: ` +
        "it shows the app's state then, not at this time"));
    for (const w of c.config_warnings) div.append(html("div", "config-warn", `config: ${w}`));
    for (const [w, n] of c.run_warnings) div.append(html("div", "warn run-warning", `${n}× ${w}`));
    if (c.messages) div.append(html("pre", "", c.messages));
    if (c.events.length) div.append(html("div", "events", "events: " + c.events.slice(-3).join(" | ")));
  }
  const list = document.getElementById("bad");
  list.replaceChildren();
  for (const b of S.bad.slice(-30).reverse())
    list.append(html("li", "", `${fmtTime(relTime(b.t))} ${b.name} = ${b.value} — ${b.error}`));
  show("bad-empty", !S.bad.length);
}

// ---------------------------------------------------------------------------------- frame

let connected = false, sliderTime = null;

function render() {
  if (!dirty) return;
  dirty = false;
  const now = sliderTime !== null ? sliderTime : (S.tLast || 0);
  document.getElementById("mode").textContent = S.mode === null ? "— (no MODE yet)" : S.mode;
  const db = document.getElementById("db");
  db.textContent = hello.mode === "log" ? "finished log" : connected ? "MOOSDB connected" : "MOOSDB not connected";
  db.className = "db " + (hello.mode === "log" || connected ? "up" : "down");
  document.getElementById("source").textContent = hello.source || "";
  document.getElementById("clock").textContent = S.t0 === null ? "" : `t = ${fmtTime(relTime(now))}`;
  for (const [f, arg] of [[renderSonar], [renderMap], [renderTimeline, now], [renderApps, now]]) {
    try { f(arg); } catch (err) { console.error(err); }
  }
  document.body.dataset.rendered = String(Date.now());
}

// at most 5 frames a second: the DB sends batches every 0.1 s, and a busy ship's laptop has
// other work to do
let lastRender = 0;
function frame(now) {
  if (now - lastRender >= 200) { lastRender = now; render(); }
  requestAnimationFrame(frame);
}

// ---------------------------------------------------------------------------------- log slider

function seek(fraction) {
  const [t0, t1] = hello.span;
  const t = t0 + (t1 - t0) * fraction;
  sliderTime = t;
  S = freshState();
  for (const ev of allEvents) { if (ev.t > t) break; apply(ev); }
  S.t0 = t0;
  layerCounts = {};
  document.getElementById("slider-time").textContent = `${fmtTime(t - t0)} / ${fmtTime(t1 - t0)}`;
  fetch(`/api/sonar?t=${t}`).then((r) => r.json()).then((m) => {
    if (sliderTime !== t) return;
    for (const ev of m.events) apply(ev);
    dirty = true;
  }).catch(() => {});
  dirty = true;
}

let seekTimer = null;
document.getElementById("slider").addEventListener("input", (e) => {
  clearTimeout(seekTimer);
  const value = Number(e.target.value) / 1000;
  seekTimer = setTimeout(() => seek(value), 60);
});

// ---------------------------------------------------------------------------------- socket

function onMessage(text) {
  let m;
  try { m = JSON.parse(text); } catch (err) { return; }
  if (m.k === "hello") {
    hello = m; connected = !!m.connected; S = freshState(); allEvents = []; layerCounts = {};
    document.getElementById("slider-bar").hidden = m.mode !== "log";
  } else if (m.k === "db") {
    connected = !!m.connected;
  } else if (m.k === "batch") {
    if (hello.mode === "log") {
      allEvents = allEvents.concat(m.events);
      seek(Number(document.getElementById("slider").value) / 1000);
    } else {
      for (const ev of m.events) apply(ev);
    }
  }
  dirty = true;
}

function connect() {
  const ws = new WebSocket(`${location.protocol === "https:" ? "wss" : "ws"}://${location.host}/ws`);
  ws.onmessage = (e) => onMessage(e.data);
  ws.onclose = () => { connected = false; dirty = true; setTimeout(connect, 1000); };
}

window.addEventListener("resize", () => { layerCounts = {}; dirty = true; });
connect();
requestAnimationFrame(frame);
