// cosim serve: the page. Plain ES modules; Plotly from the plotly package's plotly.min.js,
// loaded after the diagram is drawn (the page paints first).
import { drawDiagram, markSelected } from "./diagram.js";
import { decodeFrame, drawPlot, moveCursor, panelWidth } from "./plots.js";
import { ArmView } from "./arm3d.js";

const $ = (id) => document.getElementById(id);
const token = new URLSearchParams(location.search).get("token");
const withToken = (url) => (token ? `${url}${url.includes("?") ? "&" : "?"}token=${encodeURIComponent(token)}` : url);

// Everything the page knows; window.cosim lets the tests and the benchmark read it.
const state = {
  ws: null, session: null, diagram: null, gen: 0, selected: null,
  frames: { live: null, previous: null, pins: [] }, metrics: null,
  drawnGen: -1, draws: 0, lastDraw: null, bytes: 0, progress: null, cursorT: null,
  pending: null, inflight: false, tuning: null, tunePending: null, tuneInflight: false,
  checkpoints: [], armFrame: null, drawScheduled: false, drawMs: 0, messages: [], errors: [], progressLog: [],
  lastComplete: null, armAsked: -1, marks: {}, tab: null, drawnPlots: 0, drawnFrame: null,
};
window.cosim = state;
const arm = new ArmView($("arm3d"));

// A moment of the page's life (performance marks: the benchmark reads them).
function mark(name) {
  if (state.marks[name] === undefined) {
    state.marks[name] = performance.now();
    performance.mark(`cosim:${name}`);
  }
}

// Plotly: the preloaded script run once the diagram is drawn; drawing waits for it.
let plotlyLoading = null;
function loadPlotly() {
  if (!plotlyLoading) {
    plotlyLoading = new Promise((done, fail) => {
      if (window.Plotly) { done(); return; }
      const s = document.createElement("script");
      s.src = $("plotly-js").href;
      s.onload = () => { mark("plotly"); done(); };
      s.onerror = () => fail(new Error("plotly.min.js did not load"));
      document.head.appendChild(s);
    });
  }
  return plotlyLoading;
}

function send(msg) { state.ws.send(JSON.stringify(msg)); }

function fmt(v) {
  if (typeof v !== "number") return String(v);
  return Number.isInteger(v) ? String(v) : String(Number(v.toPrecision(6)));
}

// ------------------------------------------------------------------ connection

async function start() {
  const list = await (await fetch(withToken("/api/diagrams"))).json();
  const select = $("diagram-select");
  for (const name of list.diagrams) select.add(new Option(name, name));
  const wanted = new URLSearchParams(location.search).get("diagram") || list.diagrams[0];
  select.value = wanted;
  select.addEventListener("change", () => {
    const q = new URLSearchParams(location.search);
    q.set("diagram", select.value);
    location.search = q.toString();
  });
  connect(wanted);
}

function connect(name) {
  const columns = panelWidth($("plots"), {});  // the plots' width [px] (a panel's: the server's share)
  const url = withToken(`ws://${location.host}/ws?diagram=${encodeURIComponent(name)}&columns=${columns}`);
  const ws = new WebSocket(url);
  ws.binaryType = "arraybuffer";
  state.ws = ws;
  ws.onmessage = (ev) => {
    if (typeof ev.data === "string") onMessage(JSON.parse(ev.data));
    else onFrame(decodeFrame(ev.data));
  };
  ws.onclose = () => { showError("disconnected from the server"); };
}

function showError(text) {
  const box = $("run-error");
  box.hidden = !text;
  box.textContent = text || "";
}

function onMessage(m) {
  state.messages.push(m.type);
  if (m.type === "hello") {
    state.session = m.session;
    state.diagram = m.diagram;
    setupDiagram();
  } else if (m.type === "accepted") {
    state.gen = m.gen;
    state.inflight = false;
    // the previous run, drawn faded: the last complete run this page drew
    if (state.lastComplete && state.lastComplete.gen !== m.gen) state.frames.previous = state.lastComplete;
    state.frames.live = null;
    showError("");
    clearMessages();
    flushEdits();
  } else if (m.type === "progress") {
    if (m.gen !== state.gen) return;
    state.progress = m;
    state.progressLog.push([m.gen, m.k, performance.now()]);
    const frac = m.n ? m.k / m.n : 1;
    $("progress-bar").style.width = `${100 * frac}%`;
    $("progress-text").textContent =
      `t = ${m.t.toFixed(3)} s · tick ${m.k} / ${m.n} · ${m.engine} · run ${(1e3 * m.compute_s).toFixed(1)} ms` +
      (m.playing ? " · running" : "");
  } else if (m.type === "metrics") {
    if (m.gen !== state.gen) return;
    state.metrics = m;
    $("step-metrics").textContent = m.text;
  } else if (m.type === "run_error") {
    if (m.gen === state.gen) showError(m.message);
  } else if (m.type === "invalid") {
    if (m.op === "edit") { state.inflight = false; flushEdits(); }
    if (m.op === "tune") { state.tuneInflight = false; }
    state.errors.push(m);
    showFieldMessage(m.key, m.message, m.op);
  } else if (m.type === "checkpoint") {
    state.checkpoints.push(m);
    $("checkpoints").add(new Option(`#${m.id} t=${m.t.toFixed(3)} s`, m.id));
    $("checkpoints").value = m.id;
  } else if (m.type === "tuned") {
    state.tuneInflight = false;
    loadPlotly().then(() => {
      state.tuning = m;
      drawTuning(m);
      flushTune();
    });
  } else if (m.type === "saved") {
    $("tune-status").textContent = m.message;
  } else if (m.type === "fatal") {
    showError(m.message);
  }
}

function onFrame(f) {
  state.bytes += f.bytes;
  if (f.kind === "arm") {
    if (f.gen === state.gen) { state.armFrame = f; setupArm(f); }
    return;
  }
  if (f.slot.startsWith("pin")) {
    state.frames.pins[Number(f.slot.slice(3))] = f;
    drawAll();
    return;
  }
  if (f.gen !== state.gen) return;  // a stale run: dropped
  state.frames.live = f;
  if (f.complete) {
    // a run's last traces are drawn now (one a run: nothing to coalesce); streamed ones
    // once per animation frame, the newest: a slow draw skips frames, never queues
    state.lastComplete = f;
    drawLive();
  } else {
    scheduleDraw();
  }
}

function drawLive() {
  state.drawScheduled = false;
  const f = state.frames.live;
  if (!f || f.gen !== state.gen || state.drawnFrame === f) return;
  if (!window.Plotly) { loadPlotly().then(() => scheduleDraw()); return; }
  const t0 = performance.now();
  state.drawnPlots = drawAll();
  state.drawnFrame = f;
  state.drawnGen = f.gen;
  state.drawnK = f.k;
  state.draws += 1;
  state.lastDraw = performance.now();
  state.drawMs = state.lastDraw - t0;
  mark("first-plot");
  send({ op: "drawn", gen: f.gen, k: f.k });  // the server streams the next frame now
  if (f.complete) setTimeout(askArm, 0);  // the arm in 3-D, once the traces are drawn
}

function scheduleDraw() {
  if (!state.drawScheduled) {
    state.drawScheduled = true;
    requestAnimationFrame(drawLive);
  }
}

// The arm's frames (fk of the recorded q) are computed when the 3-D view is open.
function askArm() {
  const d = state.diagram;
  if (!d || !d.arm || !$("arm-details").open || state.armAsked === state.gen) return;
  const f = state.frames.live;
  if (!f || !f.complete || f.gen !== state.gen) return;
  state.armAsked = state.gen;
  send({ op: "arm" });
}

// ------------------------------------------------------------------ diagram, parameters

function setupDiagram() {
  const d = state.diagram;
  $("diagram-name").textContent = `${d.name} (${d.file})`;
  drawDiagram($("diagram"), d.layout, selectBlock);
  requestAnimationFrame(() => {  // painted: now the plots' code (parsed while the run runs)
    mark("diagram");
    setTimeout(() => loadPlotly().catch((e) => showError(String(e))), 0);
  });
  const plots = $("plots");
  plots.replaceChildren();
  for (const spec of d.plots) {
    const div = document.createElement("div");
    div.className = "plot";
    div.id = `plot-${spec.id.replace(":", "-")}`;
    div.dataset.group = spec.id;
    div.cosimStale = false;
    onScreenWatch.observe(div);
    if (spec.lazy) {
      const det = document.createElement("details");
      const sum = document.createElement("summary");
      sum.textContent = spec.title;
      det.append(sum, div);
      det.addEventListener("toggle", () => {
        // the server sends an open group's series (and draws it now)
        const open = [...document.querySelectorAll("#plots details")]
          .filter((e) => e.open).map((e) => e.dataset.group);
        send({ op: "view", open });
        if (det.open) drawStale();  // its traces, once the server sent them: drawLive
      });
      det.dataset.group = spec.id;
      plots.appendChild(det);
    } else {
      plots.appendChild(div);
    }
  }
  setupTabs(d.plots.filter((p) => !p.lazy).map((p) => p.id));
  const figs = $("figure-name");
  figs.replaceChildren();
  const names = d.arm ? ["joint_tracking", "tracking_error", "joint_torques", "tcp_path"] : [];
  if (d.plots.some((p) => p.id === "step")) names.push("step_response");
  names.push("signals", "diagram");
  for (const n of names) figs.add(new Option(n, n));
  const links = () => {
    for (const f of ["npz", "csv", "mat"]) {
      $(`dl-${f}`).href = withToken(`/api/s/${state.session}/download?format=${f}`);
    }
    for (const f of ["png", "svg"]) {
      $(`fig-${f}`).href = withToken(`/api/s/${state.session}/figure?name=${figs.value}&format=${f}`);
    }
  };
  figs.addEventListener("change", links);
  links();
  $("arm-view").hidden = !d.arm;
  selectBlock(d.pid[0] || d.layout.blocks[0].name);
}

function selectBlock(name) {
  state.selected = name;
  markSelected($("diagram"), name);
  const b = state.diagram.blocks[name];
  const box = $("params");
  box.replaceChildren();
  const h = document.createElement("h3");
  h.textContent = `${name}: ${b.type}${b.unit ? ` (output in ${b.unit})` : ""}`;
  box.appendChild(h);
  for (const p of b.params) box.appendChild(paramRow(name, p));
  $("tuning").hidden = b.type !== "PID";
  if (b.type === "PID") setupTuning(name);
}

function sliderToValue(s, pos) {
  const u = pos / 1000;
  return s.log ? s.min * Math.pow(s.max / s.min, u) : s.min + (s.max - s.min) * u;
}
function valueToSlider(s, v) {
  const u = s.log ? Math.log(v / s.min) / Math.log(s.max / s.min) : (v - s.min) / (s.max - s.min);
  return Math.round(1000 * Math.min(1, Math.max(0, u)));
}

function paramRow(block, p) {
  const row = document.createElement("div");
  row.className = "param";
  const key = `${block}.${p.key}`;
  row.dataset.key = key;
  const label = document.createElement("label");
  label.innerHTML = "";
  label.append(p.key, " ");
  const unit = document.createElement("span");
  unit.className = "unit";
  unit.textContent = p.unit ? `[${p.unit}]` : "";
  label.appendChild(unit);
  row.appendChild(label);
  const values = p.vector ? p.value : [p.value];
  const sliders = p.vector ? p.slider : [p.slider];
  const fields = [];
  values.forEach((v, j) => {
    const line = document.createElement(p.vector ? "div" : "span");
    if (p.vector) { line.className = "channel"; line.append(`joint ${j + 1} `); }
    const input = document.createElement("input");
    input.type = "text";
    input.value = typeof v === "object" ? JSON.stringify(v) : fmt(v);
    input.id = `field-${key}${p.vector ? `-${j}` : ""}`;
    input.disabled = !p.editable;
    fields.push(input);
    line.appendChild(input);
    const s = sliders[j];
    let slider = null;
    if (s && p.editable) {
      slider = document.createElement("input");
      slider.type = "range"; slider.min = 0; slider.max = 1000; slider.step = 1;
      slider.value = valueToSlider(s, v);
      slider.id = `slider-${key}${p.vector ? `-${j}` : ""}`;
      slider.className = s.log ? "log" : "linear";
      slider.addEventListener("input", () => {
        input.value = fmt(sliderToValue(s, Number(slider.value)));
        submit();
      });
      line.appendChild(slider);
    }
    input.addEventListener("change", submit);
    row.appendChild(line);
  });
  const msg = document.createElement("div");
  msg.className = "msg";
  msg.id = `msg-${key}`;
  row.appendChild(msg);
  function submit() {
    const value = p.vector ? fields.map((f) => f.value) : fields[0].value;
    queueEdit({ [key]: value });
  }
  return row;
}

function clearMessages() {
  for (const m of document.querySelectorAll(".msg")) m.textContent = "";
  for (const f of document.querySelectorAll("input.bad")) f.classList.remove("bad");
}

function showFieldMessage(key, message, op) {
  const base = key.replace(/\[\d+\]$/, "");
  const box = document.getElementById(`msg-${base}`) || document.getElementById(`msg-${key}`);
  if (box) {
    box.textContent = message;
    for (const f of box.parentElement.querySelectorAll("input[type=text]")) f.classList.add("bad");
  } else if (op === "tune" || op === "apply" || op === "save") {
    const t = $("tune-status");
    if (t) t.textContent = message;
  } else {
    showError(message);
  }
}

// Latest wins: one edit in flight; newer values replace the queued one.
function queueEdit(changes) {
  state.pending = { ...(state.pending || {}), ...changes };
  state.editSent = performance.now();
  flushEdits();
}
function flushEdits() {
  if (state.inflight || !state.pending) return;
  state.inflight = true;
  send({ op: "edit", changes: state.pending });
  state.pending = null;
}

// ------------------------------------------------------------------ what is drawn

// Only the plots on screen are drawn; the others are marked stale and drawn when they come
// into view (scrolled to, their tab or their group opened): a slider move costs the draws
// the user sees. Every plot records the generation it shows (cosimGen).
function plotDiv(spec) { return document.getElementById(`plot-${spec.id.replace(":", "-")}`); }

function onScreen(div) {
  if (!div || !div.isConnected || div.hidden) return false;
  const group = div.closest("details");
  if (group && !group.open) return false;
  const r = div.getBoundingClientRect();  // zero when hidden (another tab)
  return r.width > 0 && r.height > 0 && r.bottom > 0 && r.top < innerHeight &&
    r.right > 0 && r.left < innerWidth;
}

function drawOne(div, spec) {
  drawPlot(div, spec, state.frames, state.cursorT);
  div.cosimStale = false;
  div.cosimGen = state.frames.live ? state.frames.live.gen : null;
  div.cosimCursor = state.cursorT;
}

// Draw the plots on screen, mark the others stale; returns how many were drawn.
function drawAll() {
  if (!state.diagram || !window.Plotly) return 0;
  let drawn = 0;
  for (const spec of state.diagram.plots) {
    const div = plotDiv(spec);
    if (!div) continue;
    if (onScreen(div)) { drawOne(div, spec); drawn += 1; } else div.cosimStale = true;
  }
  return drawn;
}

// Draw the stale plots that are on screen now.
let staleScheduled = false;
function drawStale() {
  staleScheduled = false;
  if (!state.diagram || !window.Plotly) return;
  for (const spec of state.diagram.plots) {
    const div = plotDiv(spec);
    if (div && div.cosimStale && onScreen(div)) drawOne(div, spec);
  }
}
function scheduleStale() {
  if (!staleScheduled) { staleScheduled = true; requestAnimationFrame(drawStale); }
}
const onScreenWatch = new IntersectionObserver((entries) => {
  if (entries.some((e) => e.isIntersecting && e.target.cosimStale)) scheduleStale();
});

// The tabs of the figure groups (an arm's tracking, error, torques; "all" stacks them):
// one group on screen at a time unless "all" is chosen.
function setupTabs(groups) {
  const bar = $("plot-tabs");
  bar.replaceChildren();
  bar.hidden = groups.length < 2;
  if (groups.length < 2) { state.tab = null; return; }
  for (const id of [...groups, "all"]) {
    const b = document.createElement("button");
    b.id = `tab-${id}`;
    b.textContent = id;
    b.onclick = () => showTab(id);
    bar.appendChild(b);
  }
  showTab(groups[0]);
}

function showTab(id) {
  state.tab = id;
  for (const b of $("plot-tabs").children) b.classList.toggle("active", b.id === `tab-${id}`);
  for (const div of document.querySelectorAll("#plots > .plot")) {
    div.hidden = id !== "all" && div.dataset.group !== id;
  }
  drawStale();
}

// ------------------------------------------------------------------ run controls

$("btn-run").onclick = () => send({ op: "run" });
$("btn-pause").onclick = () => send({ op: "pause" });
$("btn-reset").onclick = () => send({ op: "reset" });
$("btn-step").onclick = () => send({ op: "step", ticks: Number($("step-ticks").value) });
$("btn-checkpoint").onclick = () => send({ op: "checkpoint" });
$("btn-rollback").onclick = () => send({ op: "rollback", id: Number($("checkpoints").value) });
$("btn-pin").onclick = () => send({ op: "pin" });
$("btn-fork").onclick = () => {
  const changes = {};
  for (const part of $("fork-changes").value.split(/[;,\s]+/)) {
    const [k, v] = part.split("=");
    if (k && v !== undefined) changes[k.trim()] = v.trim();
  }
  send({ op: "fork", id: Number($("checkpoints").value), changes });
};

// ------------------------------------------------------------------ tuning panel

function setupTuning(block) {
  const d = state.diagram;
  const box = $("tuning");
  box.innerHTML = "";
  const title = document.createElement("h3");
  title.textContent = `tune ${block}`;
  box.appendChild(title);
  const row = (html) => { const r = document.createElement("div"); r.className = "row"; r.innerHTML = html; box.appendChild(r); return r; };
  let joints = "";
  for (let j = 0; j < d.n_joints; j++) joints += `<option value="${j}">joint ${j + 1}</option>`;
  row(`<label>joint <select id="tune-joint">${joints}</select></label>
       <label>form <select id="tune-form"><option>pidf</option><option>pid</option><option>pi</option><option>pd</option><option>p</option></select></label>`);
  row(`<label>crossover <input id="tune-crossover" type="range" min="0" max="1000" value="500"></label> <span id="tune-crossover-text"></span>`);
  row(`<label>phase margin <input id="tune-pm" type="range" min="20" max="85" value="60"></label> <span id="tune-pm-text"></span>`);
  if (d.arm) row(`<label>pose q [rad] <input id="tune-q" type="text" size="40" value="${d.nominal_q.map(fmt).join(", ")}"></label>`);
  row(`<button id="tune-apply">apply</button> <button id="tune-save">save to ${d.file}</button> <span id="tune-status"></span>`);
  row(`<div id="tune-gains"></div><div id="tune-margins"></div>`);
  const bode = document.createElement("div"); bode.className = "plot"; bode.id = "tune-bode";
  const step = document.createElement("div"); step.className = "plot"; step.id = "tune-step";
  box.append(bode, step);
  const crossoverHz = () => 0.5 * Math.pow(100, Number($("tune-crossover").value) / 1000);  // 0.5 .. 50 Hz
  const request = () => {
    $("tune-crossover-text").textContent = `${crossoverHz().toPrecision(3)} Hz`;
    $("tune-pm-text").textContent = `${$("tune-pm").value} deg`;
    const msg = { op: "tune", block, joint: Number($("tune-joint").value),
      crossover: Number(crossoverHz().toPrecision(6)), phase_margin: Number($("tune-pm").value),
      form: $("tune-form").value };
    if (d.arm) msg.q = $("tune-q").value.split(",").map((x) => Number(x));
    state.tunePending = msg;
    flushTune();
  };
  for (const id of ["tune-joint", "tune-form", "tune-crossover", "tune-pm"]) $(id).addEventListener("input", request);
  if (d.arm) $("tune-q").addEventListener("change", request);
  $("tune-apply").onclick = () => send({ op: "apply", block });
  $("tune-save").onclick = () => send({ op: "save", block });
  $("tune-crossover").value = Math.round(1000 * Math.log(10 / 0.5) / Math.log(100));  // 10 Hz
  request();
}

function flushTune() {
  if (state.tuneInflight || !state.tunePending) return;
  state.tuneInflight = true;
  send(state.tunePending);
  state.tunePending = null;
}

function drawTuning(m) {
  const g = m.gains, mg = m.margins;
  $("tune-gains").textContent = `${m.plant} · ${m.form}: kp ${fmt(g.kp)}, ki ${fmt(g.ki)}, kd ${fmt(g.kd)}, tf ${fmt(g.tf)}`;
  const box = $("tune-margins");
  box.textContent = `GM ${mg.gain_margin_db === null ? "inf" : mg.gain_margin_db.toFixed(2) + " dB"} · ` +
    `PM ${mg.phase_margin === null ? "inf" : mg.phase_margin.toFixed(2) + " deg"} · ` +
    `crossover ${mg.crossover === null ? "none" : mg.crossover.toFixed(3) + " rad/s"}` +
    (mg.sampled_phase_margin !== null ? ` · sampled PM ${mg.sampled_phase_margin.toFixed(2)} deg` : "") +
    ` · ${m.message}`;
  box.dataset.gm = mg.gain_margin; box.dataset.pm = mg.phase_margin; box.dataset.wc = mg.crossover;
  box.dataset.wg = mg.phase_crossover;
  const b = m.bode;
  const marks = [];
  if (mg.crossover !== null) marks.push({ type: "line", xref: "x", yref: "paper", x0: mg.crossover, x1: mg.crossover, y0: 0, y1: 1, line: { color: "#2ca02c", dash: "dot" } });
  if (mg.phase_crossover !== null) marks.push({ type: "line", xref: "x", yref: "paper", x0: mg.phase_crossover, x1: mg.phase_crossover, y0: 0, y1: 1, line: { color: "#d62728", dash: "dot" } });
  Plotly.react("tune-bode", [
    { x: b.w, y: b.mag_db, name: "|L| [dB]", line: { color: "#1f77b4" } },
    { x: b.w, y: b.phase, name: "phase [deg]", yaxis: "y2", line: { color: "#ff7f0e" } },
  ], {
    title: { text: `Bode of L = C P: PM ${mg.phase_margin?.toFixed(1)} deg at ${mg.crossover?.toFixed(1)} rad/s`, font: { size: 12 } },
    margin: { l: 50, r: 50, t: 28, b: 30 }, xaxis: { type: "log", title: { text: "w [rad/s]" } },
    yaxis: { title: { text: "dB" } }, yaxis2: { overlaying: "y", side: "right", title: { text: "deg" } },
    shapes: marks, legend: { font: { size: 9 } },
  }, { displaylogo: false });
  Plotly.react("tune-step", [
    { x: m.step.t, y: m.step.y, name: "continuous" },
    { x: m.step.ts, y: m.step.ys, name: "sampled", line: { shape: "hv", dash: "dot" } },
  ], { title: { text: "closed-loop step (unit reference)", font: { size: 12 } },
    margin: { l: 50, r: 10, t: 28, b: 30 }, xaxis: { title: { text: "t [s]" } } }, { displaylogo: false });
}

// ------------------------------------------------------------------ arm in 3-D, scrubber

function setupArm(f) {
  arm.set(f);
  const sc = $("scrubber");
  sc.max = f.length - 1;
  if (Number(sc.value) > f.length - 1) sc.value = f.length - 1;
  scrubTo(Number(sc.value));
}

function scrubTo(i) {
  const f = state.armFrame;
  if (!f) return;
  arm.draw(i);
  state.cursorT = f.t[i];
  $("scrub-time").textContent = `t = ${f.t[i].toFixed(3)} s`;
  if (!window.Plotly) return;
  for (const div of document.querySelectorAll("#plots .plot")) {
    if (!div.layout || div.cosimCursor === state.cursorT) continue;
    if (onScreen(div)) {
      moveCursor(div, state.cursorT);
      div.cosimCursor = state.cursorT;
    } else {
      div.cosimStale = true;  // the cursor drawn with the plot when it comes into view
    }
  }
}

$("scrubber").addEventListener("input", () => scrubTo(Number($("scrubber").value)));
$("arm-details").addEventListener("toggle", askArm);
$("azimuth").addEventListener("input", () => { arm.azimuth = Number($("azimuth").value); arm.draw(arm.index); });
let playing = null;
$("btn-play3d").onclick = () => {
  if (playing) { cancelAnimationFrame(playing); playing = null; $("btn-play3d").textContent = "play"; return; }
  $("btn-play3d").textContent = "pause";
  const f = state.armFrame;
  const t0 = performance.now(), i0 = Number($("scrubber").value);
  const frameDt = (f.t[f.length - 1] - f.t[0]) / Math.max(1, f.length - 1);
  const tick = () => {
    const i = Math.min(f.length - 1, i0 + Math.floor((performance.now() - t0) / 1000 / frameDt));
    $("scrubber").value = i;
    scrubTo(i);
    if (i < f.length - 1) playing = requestAnimationFrame(tick);
    else { playing = null; $("btn-play3d").textContent = "play"; }
  };
  playing = requestAnimationFrame(tick);
};

start();
