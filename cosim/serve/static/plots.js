// Traces: the binary float32 frames and the Plotly figures drawn from them.

// A frame: uint32 header length, JSON header (padded to 4 bytes), float32 time + series.
export function decodeFrame(buf) {
  const size = new DataView(buf).getUint32(0, true);
  const head = JSON.parse(new TextDecoder().decode(new Uint8Array(buf, 4, size)));
  const n = head.length;
  const values = new Float32Array(buf, 4 + size);
  head.t = values.subarray(0, n);
  head.series = {};
  head.names.forEach((name, i) => { head.series[name] = values.subarray((i + 1) * n, (i + 2) * n); });
  head.bytes = buf.byteLength;
  head.recv = performance.now();
  return head;
}

export const JOINT_COLORS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b",
  "#e377c2", "#7f7f7f"];

function color(j) { return j < 0 ? "#555555" : JOINT_COLORS[j % JOINT_COLORS.length]; }

// Panel p of a figure: its axes' suffix ("" for the first, then "2", "3", ...).
const ax = (p) => (p === 0 ? "" : String(p + 1));
// The height of a figure of `rows` panel rows [px].
const ROW_PX = 150, FIGURE_PX = 240;

// The grid of a plot spec: one panel per joint (two columns) or one panel.
export function gridOf(spec) {
  const n = spec.panels ? spec.panels.length : 1;
  const cols = n > 1 ? 2 : 1;
  return { n, cols, rows: Math.ceil(n / cols) };
}

// The pixel width of a panel's plot area in `div` (the traces' decimation).
export function panelWidth(div, spec) {
  const { cols } = gridOf(spec);
  return Math.max(50, Math.round((div.clientWidth - 65) / cols));
}

function traceOf(frame, s, opts, panel) {
  const [name, joint, role] = s;
  const y = frame.series[name];
  if (!y) return null;
  return {
    x: frame.t, y, type: "scatter", mode: "lines", name: opts.prefix + name,
    xaxis: `x${ax(panel)}`, yaxis: `y${ax(panel)}`,
    line: { color: opts.color || (role === "ref" ? "#262626" : color(joint)),
      width: opts.width || 1.3, dash: role === "ref" ? "dash" : (opts.dash || "solid") },
    // hover on the live run only: a trace with hover costs Plotly about twice the time
    opacity: opts.opacity ?? 1, hoverinfo: opts.hover === false ? "skip" : "x+y+name",
    showlegend: opts.legend ?? true,
  };
}

// Draw one plot spec with the live frame, the previous run (faded) and the pinned runs:
// one figure (one Plotly.react), its panels per joint as subplots of their own y scale.
export function drawPlot(div, spec, frames, cursorT) {
  const { n, cols, rows } = gridOf(spec);
  const panelOf = (s) => (spec.panels ? Math.min(n - 1, Math.max(0, s[1])) : 0);
  const traces = [];
  const legend = !spec.panels && spec.series.length <= 12;
  frames.pins.forEach((pin, i) => {
    for (const s of spec.series) {
      const tr = traceOf(pin, s, { prefix: `pin ${i + 1} `, opacity: 0.55, dash: "dot",
        legend: false, hover: false }, panelOf(s));
      if (tr) traces.push(tr);
    }
  });
  if (frames.previous) {  // what the edit changed: the previous run's outputs, not its references
    for (const s of spec.series) {
      if (s[2] === "ref") continue;
      const tr = traceOf(frames.previous, s, { prefix: "previous ", opacity: 0.3, legend: false,
        color: "#9a9a9a", hover: false }, panelOf(s));
      if (tr) traces.push(tr);
    }
  }
  if (frames.live) {
    for (const s of spec.series) {
      const tr = traceOf(frames.live, s, { prefix: "", legend }, panelOf(s));
      if (tr) traces.push(tr);
    }
  }
  const limits = spec.limits || [];
  if (frames.live && limits.length) {  // saturation: at 99.9 % of the limit, per panel
    for (const s of spec.series) {
      const [name, joint] = s;
      const y = frames.live.series[name], lim = limits[joint];
      if (!y || !(lim > 0)) continue;
      const xs = [], ys = [];
      for (let i = 0; i < y.length; i++) {
        if (Math.abs(y[i]) >= 0.999 * lim) { xs.push(frames.live.t[i]); ys.push(y[i]); }
      }
      if (!xs.length) continue;
      const p = panelOf(s);
      traces.push({ x: xs, y: ys, type: "scatter", mode: "markers", name: `saturated ${name}`,
        xaxis: `x${ax(p)}`, yaxis: `y${ax(p)}`, showlegend: false,
        marker: { color: "#a40000", symbol: "x", size: 6 } });
    }
  }
  const tEnd = frames.live && frames.live.t_end;
  const layout = {
    title: { text: spec.title, font: { size: 12 } },
    margin: { l: 55, r: 10, t: 28, b: 30 }, showlegend: legend, legend: { font: { size: 9 } },
    uirevision: spec.id, annotations: [], shapes: [],
  };
  const gap = 0.06, hgap = 0.08;
  for (let p = 0; p < n; p++) {
    const r = Math.floor(p / cols), c = p % cols;
    const x0 = c / cols + (c ? hgap / 2 : 0), x1 = (c + 1) / cols - (c < cols - 1 ? hgap / 2 : 0);
    const y1 = 1 - r / rows - (r ? gap / 2 : 0), y0 = 1 - (r + 1) / rows + (r < rows - 1 ? gap / 2 : 0);
    const last = r === rows - 1 || p + cols >= n;
    // the axes' type given: Plotly would otherwise scan every trace for dates and categories
    layout[`xaxis${ax(p)}`] = { type: "linear", domain: [x0, x1], anchor: `y${ax(p)}`, showticklabels: last,
      title: { text: last ? "t [s]" : "" }, ...(p ? { matches: "x" } : {}),
      ...(tEnd ? { range: [0, tEnd] } : {}) };
    layout[`yaxis${ax(p)}`] = { type: "linear", domain: [y0, y1], anchor: `x${ax(p)}`,
      title: { text: c === 0 ? spec.unit : "" } };
    if (spec.panels) {
      layout.annotations.push({ text: spec.panels[p], xref: `x${ax(p)} domain`,
        yref: `y${ax(p)} domain`, x: 0.01, y: 1, xanchor: "left", yanchor: "top",
        showarrow: false, font: { size: 10, color: "#444" } });
    }
  }
  for (const s of spec.series) {  // the limits ±tau_max of each panel's joint, dashed
    const lim = limits[s[1]];
    if (!(lim > 0)) continue;
    const p = panelOf(s);
    for (const sign of [1, -1]) {
      layout.shapes.push({ type: "line", xref: `x${ax(p)} domain`, yref: `y${ax(p)}`,
        x0: 0, x1: 1, y0: sign * lim, y1: sign * lim, name: "limit",
        line: { color: "#444", dash: "dash", width: 1 } });
    }
  }
  if (cursorT !== null && cursorT !== undefined) layout.shapes.push(...cursorShapes(cursorT, n));
  div.cosimPanels = n;
  const height = spec.panels ? rows * ROW_PX + 60 : FIGURE_PX;
  if (div.style.height !== `${height}px`) div.style.height = `${height}px`;
  Plotly.react(div, traces, layout, { displaylogo: false, responsive: true });
}

export function cursorShapes(t, n = 1) {
  const out = [];
  for (let p = 0; p < n; p++) {
    out.push({ type: "line", xref: `x${ax(p)}`, yref: `y${ax(p)} domain`, x0: t, x1: t, y0: 0,
      y1: 1, line: { color: "#b07d00", width: 1.5 }, name: "cursor" });
  }
  return out;
}

export function moveCursor(div, t) {
  if (!div.layout) return;
  const shapes = (div.layout.shapes || []).filter((s) => s.name !== "cursor");
  shapes.push(...cursorShapes(t, div.cosimPanels || 1));
  Plotly.relayout(div, { shapes });
}
