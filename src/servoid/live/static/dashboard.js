// servoid live dashboard: polls /api/state (values, counts, warnings) and /api/history (the charts).
"use strict";
const $ = (id) => document.getElementById(id);
const COLORS = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22"];
let names = null;
// keyed by parameter name (any identifier: "constructor" or "toString" found an Object's own member and drew
// nothing) and "output-error", which no parameter can be called (a parameter "error" took the output error's chart)
const charts = Object.create(null);
const ranges = Object.create(null);   // each estimate chart's y range (estimateRange)

function text(v, digits) {
  if (v === null || v === undefined) return "\u2013";
  if (typeof v !== "number") return String(v);
  return Number.isInteger(v) && Math.abs(v) < 1e15 ? String(v) : v.toPrecision(digits || 6);
}

// the machine's time t: the digits that tell samples h apart, at least 6 (servoid.live.link.clock_text); on the
// Unix-epoch clock 1766636008.059 where 6 significant digits read 1.76664e+9 for the whole run
function clockText(v, h) {
  if (typeof v !== "number" || !isFinite(v) || v === 0 || !(h > 0)) return text(v, 6);
  const digits = Math.max(6, Math.min(17, Math.ceil(Math.log10(Math.abs(v) / h)) + 2));
  return String(Number(v.toPrecision(digits)));
}

// one shown value: its exact JSON value in data-value, a rounded text for the eye
function show(id, v, digits) {
  const el = $(id);
  if (!el) return;
  el.dataset.value = v === null || v === undefined ? "null" : String(v);
  el.textContent = text(v, digits);
}

function buildTable(state) {
  names = Object.keys(state.parameters);
  const body = document.querySelector("#estimates tbody");
  body.innerHTML = "";
  for (const n of names) {
    const tr = document.createElement("tr");
    tr.innerHTML = `<th>${n}</th><td id="v-parameters-${n}" data-value=""></td><td id="v-std2-${n}" data-value=""></td>` +
                   `<td id="v-true-${n}" data-value=""></td><td id="v-error-${n}" data-value=""></td>`;
    body.appendChild(tr);
  }
}

function render(state) {
  if (names === null) buildTable(state);
  const st = $("status");
  st.textContent = state.running ? "running" : "ended: " + state.ended;
  st.className = "status " + (state.running ? "running" : "ended");
  for (const k of ["method", "samples", "t", "rate_hz", "lag_ms", "dropped", "duplicates", "reordered", "malformed",
                   "late", "stalls", "output_error_rms", "excitation"]) {
    show("v-" + k, state[k], k === "rate_hz" || k === "lag_ms" ? 4 : 6);
  }
  sampleTime = state.sample_time;
  $("v-t").textContent = clockText(state.t, sampleTime);
  for (const n of names) {
    const v = state.parameters[n], s = state.std[n];
    show("v-parameters-" + n, v, 7);
    const el = $("v-std2-" + n);
    el.dataset.value = s === null ? "null" : String(s);
    el.textContent = s === null ? "\u2013" : "\u00b1" + (2 * s).toPrecision(3);
    const tr = state.true ? state.true[n] : null;
    show("v-true-" + n, tr, 7);
    show("v-error-" + n, tr === null || v === null || tr === 0 ? null : 100 * (v - tr) / tr, 3);
  }
  const ul = $("warnings");
  ul.innerHTML = "";
  for (const w of state.warnings) {
    const li = document.createElement("li");
    li.textContent = w;
    ul.appendChild(li);
  }
  if (!state.warnings.length) ul.innerHTML = '<li class="none">none</li>';
  ul.dataset.count = String(state.warnings.length);
  document.body.dataset.samples = String(state.samples);
}

// The y range of an estimate's chart: the estimate over the whole history and its latest +/-2 std band, padded by 5 %.
// The band of the start-up (a std hundreds of times the value's, before the data identify anything) is clipped
// to it: scaled to that band, the estimate and its settled band were a flat line at 0.
function estimateRange(p, lo, hi) {
  let min = Infinity, max = -Infinity;
  for (const v of p) if (v !== null) { min = Math.min(min, v); max = Math.max(max, v); }
  for (let k = p.length - 1; k >= 0; k--) {
    if (p[k] === null) continue;
    if (lo[k] !== null) { min = Math.min(min, lo[k]); max = Math.max(max, hi[k]); }
    break;
  }
  if (!(min <= max)) return null;
  const pad = max > min ? 0.05 * (max - min) : Math.max(0.01 * Math.abs(max), 1e-12);
  return [min - pad, max + pad];
}

function chart(key, title, series, bands, yRange) {
  const width = Math.max(($("charts").clientWidth || 800) - 20, 400);
  const scales = {x: {time: false}};
  if (yRange) scales.y = {range: (u, dataMin, dataMax) => yRange() || [dataMin, dataMax]};
  const opts = {title: title, width: width, height: 170, series: [{label: "t (s)"}].concat(series),
                bands: bands, scales: scales, legend: {live: false}};
  const div = document.createElement("div");
  div.id = "chart-" + key;
  $("charts").appendChild(div);
  charts[key] = new uPlot(opts, [[]].concat(series.map(() => [])), div);
  return charts[key];
}

// The charts' time axis: a stream whose clock is far from 0 (the Unix time, an uptime) is drawn from its first point
// (its labels, 1,766,636,001.5 ..., ran into each other), the origin said above the charts; one from 0 as it is.
let origin = null;
let sampleTime = 0;   // the run's, from /api/state
const ORIGIN_FROM = 1e4;

function drawHistory(h) {
  if (names === null) return;
  if (origin === null && h.t.length) {
    origin = Math.abs(h.t[0]) >= ORIGIN_FROM ? h.t[0] : 0;
    const el = $("time-origin");
    el.dataset.value = String(origin);
    el.textContent = origin ? "time axis: s since t = " + clockText(origin, sampleTime) + " s (the machine's clock)" : "";
  }
  const x = origin ? h.t.map((v) => v - origin) : h.t;
  names.forEach((n, i) => {
    const c = COLORS[i % COLORS.length];
    const p = h.parameters[n], s = h.std[n];
    const lo = p.map((v, k) => (v === null || s[k] === null ? null : v - 2 * s[k]));
    const hi = p.map((v, k) => (v === null || s[k] === null ? null : v + 2 * s[k]));
    if (!charts[n]) {
      chart(n, n + " (estimate \u00b12 std)",
            [{label: n, stroke: c, width: 1.5}, {label: "-2 std", stroke: c + "55", width: 0.5},
             {label: "+2 std", stroke: c + "55", width: 0.5}],
            [{series: [3, 2], fill: c + "22"}], () => ranges[n]);
    }
    ranges[n] = estimateRange(p, lo, hi);
    charts[n].setData([x, p, lo, hi]);
    const div = $("chart-" + n), y = charts[n].scales.y, xs = charts[n].scales.x;
    div.dataset.ymin = String(y.min);
    div.dataset.ymax = String(y.max);
    div.dataset.xmin = String(xs.min);
    div.dataset.xmax = String(xs.max);
  });
  const oe = "output-error";
  if (!charts[oe]) chart(oe, "output error (rms per history point)", [{label: "rms", stroke: "#444", width: 1}], []);
  charts[oe].setData([x, h.output_error_rms]);
}

let last = null;     // the last state the server sent, and when (the page's clock)
let lastAt = null;

// the server gone: servoid live closes its dashboard when the run ends, so a page that had seen the end says so
// (it read "no connection" over the run's end), and one that had not says what it last saw and when
function lostConnection() {
  const st = $("status");
  if (last && !last.running) {
    st.textContent = "ended: " + last.ended + " (the server has closed; the run's result.json holds its estimates)";
    st.className = "status ended";
  } else {
    st.textContent = last
      ? "no connection since " + lastAt.toLocaleTimeString() + ": the run may have ended (servoid live closes its " +
        "dashboard then and writes result.json) or the link to it failed; the values shown are from that time"
      : "no connection: is servoid live running with this --http address?";
    st.className = "status";
  }
}

async function poll() {
  try {
    const r = await fetch("/api/state", {cache: "no-store"});
    if (!r.ok) throw new Error("HTTP " + r.status);
    const state = await r.json();
    render(state);
    last = state;
    lastAt = new Date();
  } catch (e) {
    lostConnection();
  }
}

async function pollHistory() {
  try {
    const r = await fetch("/api/history", {cache: "no-store"});
    drawHistory(await r.json());
  } catch (e) { /* the state poll reports the connection */ }
}

async function start() {
  await poll();
  await pollHistory();
  setInterval(poll, 500);
  setInterval(pollHistory, 1000);
}
start();
