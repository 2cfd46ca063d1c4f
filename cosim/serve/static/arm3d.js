// The arm in 3-D as SVG: joint origins from fk of the recorded q, the TCP path, a simple
// orthographic view (azimuth from the slider, 25 degrees elevation).
const NS = "http://www.w3.org/2000/svg";

export class ArmView {
  constructor(svg) { this.svg = svg; this.frame = null; this.azimuth = 35; this.index = 0; }

  set(frame) {
    this.frame = frame;
    const n = frame.joints;
    this.points = [];  // [frame][joint] -> [x, y, z]
    for (let i = 0; i < frame.length; i++) {
      const row = [];
      for (let j = 0; j < n; j++) {
        row.push([frame.series[`x${j}`] ? frame.series[`x${j}`][i] : 0,
          frame.series[`y${j}`][i], frame.series[`z${j}`][i]]);
      }
      this.points.push(row);
    }
    let r = 0.1;
    for (const row of this.points) for (const p of row) r = Math.max(r, Math.hypot(...p));
    this.radius = r * 1.1;
    this.draw(Math.min(this.index, frame.length - 1));
  }

  project(p) {
    const a = this.azimuth * Math.PI / 180, e = 25 * Math.PI / 180;
    const x = p[0] * Math.cos(a) - p[1] * Math.sin(a);
    const y = p[0] * Math.sin(a) + p[1] * Math.cos(a);
    const z = p[2];
    return [x / this.radius, -(z * Math.cos(e) - y * Math.sin(e)) / this.radius];
  }

  draw(index) {
    if (!this.frame) return;
    this.index = index;
    const svg = this.svg;
    svg.replaceChildren();
    const line = (pts, cls) => {
      const e = document.createElementNS(NS, "polyline");
      e.setAttribute("points", pts.map((p) => this.project(p).join(",")).join(" "));
      e.setAttribute("class", cls);
      svg.appendChild(e);
      return e;
    };
    const r = this.radius;
    for (let k = -2; k <= 2; k++) {
      line([[k * r / 2.5, -r, 0], [k * r / 2.5, r, 0]], "floor");
      line([[-r, k * r / 2.5, 0], [r, k * r / 2.5, 0]], "floor");
    }
    const last = this.points[0].length - 1;
    line(this.points.map((row) => row[last]), "tcp").setAttribute("id", "tcp-path");
    const links = line(this.points[index], "link");
    links.setAttribute("id", "arm-links");
    for (const p of this.points[index]) {
      const c = document.createElementNS(NS, "circle");
      const [x, y] = this.project(p);
      c.setAttribute("cx", x); c.setAttribute("cy", y); c.setAttribute("r", 0.025);
      c.setAttribute("class", "joint");
      svg.appendChild(c);
    }
  }
}
