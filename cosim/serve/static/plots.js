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
  return head;
}

export const JOINT_COLORS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b",
  "#e377c2", "#7f7f7f"];

function color(j) { return j < 0 ? "#555555" : JOINT_COLORS[j % JOINT_COLORS.length]; }

function traceOf(frame, s, opts) {
  const [name, joint, role] = s;
  const y = frame.series[name];
  if (!y) return null;
  return {
    x: frame.t, y, type: "scatter", mode: "lines", name: opts.prefix + name,
    line: { color: opts.color || color(joint), width: opts.width || 1.4,
      dash: role === "ref" ? "dash" : (opts.dash || "solid") },
    opacity: opts.opacity ?? 1, hoverinfo: "x+y+name", showlegend: opts.legend ?? true,
  };
}

// Draw one plot spec with the live frame, the previous run (faded) and the pinned runs.
export function drawPlot(div, spec, frames, cursorT) {
  const traces = [];
  frames.pins.forEach((pin, i) => {
    for (const s of spec.series) {
      const tr = traceOf(pin, s, { prefix: `pin ${i + 1} `, opacity: 0.55, dash: "dot",
        legend: false });
      if (tr) traces.push(tr);
    }
  });
  if (frames.previous) {
    for (const s of spec.series) {
      const tr = traceOf(frames.previous, s, { prefix: "previous ", opacity: 0.3, legend: false,
        color: "#9a9a9a" });
      if (tr) traces.push(tr);
    }
  }
  if (frames.live) {
    for (const s of spec.series) {
      const tr = traceOf(frames.live, s, { prefix: "" });
      if (tr) traces.push(tr);
    }
  }
  if (frames.live && spec.limits && spec.limits.length) {  // saturation: at 99.9 % of the limit
    const xs = [], ys = [];
    for (const [name, joint] of spec.series) {
      const y = frames.live.series[name], lim = spec.limits[joint];
      if (!y || !(lim > 0)) continue;
      for (let i = 0; i < y.length; i++) {
        if (Math.abs(y[i]) >= 0.999 * lim) { xs.push(frames.live.t[i]); ys.push(y[i]); }
      }
    }
    traces.push({ x: xs, y: ys, type: "scatter", mode: "markers", name: "saturated",
      marker: { color: "#a40000", symbol: "x", size: 6 } });
  }
  const shapes = [];
  for (const lim of new Set(spec.limits || [])) {
    for (const sign of [1, -1]) {
      shapes.push({ type: "line", xref: "paper", x0: 0, x1: 1, y0: sign * lim, y1: sign * lim,
        line: { color: "#444", dash: "dash", width: 1 }, name: "limit" });
    }
  }
  if (cursorT !== null && cursorT !== undefined) shapes.push(cursorShape(cursorT));
  const layout = {
    title: { text: spec.title, font: { size: 12 } }, margin: { l: 55, r: 10, t: 28, b: 30 },
    yaxis: { title: { text: spec.unit } }, xaxis: { title: { text: "t [s]" } },
    shapes, showlegend: spec.series.length <= 12, legend: { font: { size: 9 } },
    uirevision: spec.id,
  };
  if (frames.live && frames.live.t_end) layout.xaxis.range = [0, frames.live.t_end];
  Plotly.react(div, traces, layout, { displaylogo: false, responsive: true });
}

export function cursorShape(t) {
  return { type: "line", xref: "x", yref: "paper", x0: t, x1: t, y0: 0, y1: 1,
    line: { color: "#b07d00", width: 1.5 }, name: "cursor" };
}

export function moveCursor(div, t) {
  if (!div.layout) return;
  const shapes = (div.layout.shapes || []).filter((s) => s.name !== "cursor");
  shapes.push(cursorShape(t));
  Plotly.relayout(div, { shapes });
}
