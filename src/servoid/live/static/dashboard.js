// servoid live dashboard: polls /api/state (values, counts, warnings) and /api/history (the charts).
"use strict";
const $ = (id) => document.getElementById(id);
const COLORS = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22"];
let names = null;
const charts = {};

function text(v, digits) {
  if (v === null || v === undefined) return "\u2013";
  if (typeof v !== "number") return String(v);
  return Number.isInteger(v) && Math.abs(v) < 1e15 ? String(v) : v.toPrecision(digits || 6);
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

function chart(key, title, series, bands) {
  const width = Math.max(($("charts").clientWidth || 800) - 20, 400);
  const opts = {title: title, width: width, height: 170, series: [{label: "t (s)"}].concat(series),
                bands: bands, scales: {x: {time: false}}, legend: {live: false}};
  const div = document.createElement("div");
  $("charts").appendChild(div);
  charts[key] = new uPlot(opts, [[]].concat(series.map(() => [])), div);
  return charts[key];
}

function drawHistory(h) {
  if (names === null) return;
  names.forEach((n, i) => {
    const c = COLORS[i % COLORS.length];
    const p = h.parameters[n], s = h.std[n];
    const lo = p.map((v, k) => (v === null || s[k] === null ? null : v - 2 * s[k]));
    const hi = p.map((v, k) => (v === null || s[k] === null ? null : v + 2 * s[k]));
    if (!charts[n]) {
      chart(n, n + " (estimate \u00b12 std)",
            [{label: n, stroke: c, width: 1.5}, {label: "-2 std", stroke: c + "55", width: 0.5},
             {label: "+2 std", stroke: c + "55", width: 0.5}],
            [{series: [3, 2], fill: c + "22"}]);
    }
    charts[n].setData([h.t, p, lo, hi]);
  });
  if (!charts.error) chart("error", "output error (rms per history point)", [{label: "rms", stroke: "#444", width: 1}], []);
  charts.error.setData([h.t, h.output_error_rms]);
}

async function poll() {
  try {
    const r = await fetch("/api/state", {cache: "no-store"});
    render(await r.json());
  } catch (e) {
    $("status").textContent = "no connection";
    $("status").className = "status";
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
