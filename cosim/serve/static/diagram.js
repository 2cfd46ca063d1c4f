// The block diagram as SVG, from the server's layout (the layout of `cosim diagram`).
const NS = "http://www.w3.org/2000/svg";

function el(name, attrs, parent) {
  const e = document.createElementNS(NS, name);
  for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, v);
  if (parent) parent.appendChild(e);
  return e;
}

function text(parent, x, y, str, size, extra = {}) {
  const t = el("text", { x, y, "font-size": size, ...extra }, parent);
  t.textContent = str;
  return t;
}

// Draw `layout` into `svg`; y is up in the layout, down in SVG.
export function drawDiagram(svg, layout, onSelect) {
  svg.replaceChildren();
  const [x0, y0, x1, y1] = layout.extent;
  svg.setAttribute("viewBox", `${x0} ${-y1} ${x1 - x0} ${y1 - y0}`);
  const defs = el("defs", {}, svg);
  const marker = el("marker", { id: "arrow", viewBox: "0 0 10 10", refX: 10, refY: 5,
    markerWidth: 5, markerHeight: 5, orient: "auto-start-reverse" }, defs);
  el("path", { d: "M 0 0 L 10 5 L 0 10 z", fill: "#262626" }, marker);
  for (const c of layout.connections) {
    const d = c.points.map((p, i) => `${i ? "L" : "M"} ${p[0]} ${-p[1]}`).join(" ");
    el("path", { d, class: "wire" + (c.feedback ? " feedback" : ""), "marker-end": "url(#arrow)",
      "data-connection": `${c.src} -> ${c.dst}` }, svg);
  }
  for (const l of layout.labels) {
    text(svg, l.x, -l.y, l.text, 0.22, { fill: "#1a3e72" });
  }
  for (const b of layout.blocks) {
    const g = el("g", { class: "block", "data-block": b.name, id: `block-${b.name}` }, svg);
    el("rect", { x: b.x, y: -b.y, width: b.w, height: b.h, rx: 0.12 }, g);
    const cx = b.x + b.w / 2, cy = -b.y + b.h / 2;
    text(g, cx, cy - 0.05, b.name, 0.28, { "text-anchor": "middle", "font-weight": "bold" });
    text(g, cx, cy + 0.25, b.type, 0.2, { "text-anchor": "middle", "font-style": "italic",
      fill: "#555" });
    for (const p of b.inputs) text(g, b.x + 0.07, -p.y + 0.07, p.name, 0.18, { fill: "#555" });
    for (const p of b.outputs) {
      text(g, b.x + b.w - 0.07, -p.y + 0.07, p.name, 0.18, { fill: "#555", "text-anchor": "end" });
    }
    g.addEventListener("click", () => onSelect(b.name));
  }
}

export function markSelected(svg, name) {
  for (const g of svg.querySelectorAll(".block")) {
    g.classList.toggle("selected", g.dataset.block === name);
  }
}
