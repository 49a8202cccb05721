// Each agent's per-step solve time [ms] against race time [s], in SVG pixels. Fallback plans are
// hollow triangles on the line, so they stand out without relying on colour.
import { el, clear } from "./svg.js";

function niceStep(range, ticks) {
  const raw = range / Math.max(1, ticks);
  const mag = 10 ** Math.floor(Math.log10(raw));
  const n = raw / mag;
  return (n < 1.5 ? 1 : n < 3 ? 2 : n < 7 ? 5 : 10) * mag;
}

export class SolvePlot {
  constructor(svg) {
    this.svg = svg;
  }

  render(model, k) {
    const svg = this.svg;
    clear(svg);
    const W = Math.max(200, svg.clientWidth || 360), H = Math.max(120, svg.clientHeight || 190);
    svg.setAttribute("viewBox", `0 0 ${W} ${H}`);
    const pad = { l: 44, r: 10, t: 10, b: 30 };
    const series = model ? model.solveSeries(k) : new Map();
    let tMax = 1, msMax = 1, count = 0;
    const tNow = model?.frames[k]?.time ?? 0;
    tMax = Math.max(tMax, tNow);
    for (const pts of series.values()) {
      for (const p of pts) { tMax = Math.max(tMax, p.t); msMax = Math.max(msMax, p.ms); count++; }
    }
    svg.setAttribute("data-points", String(count));
    const yStep = niceStep(msMax, 4), xStep = niceStep(tMax, 6);
    const yTop = Math.ceil(msMax / yStep) * yStep;
    const X = (t) => pad.l + (t / tMax) * (W - pad.l - pad.r);
    const Y = (ms) => H - pad.b - (ms / yTop) * (H - pad.t - pad.b);
    const axes = el("g", { "font-family": "system-ui, sans-serif", "font-size": 11, fill: "#333333" }, svg);
    for (let v = 0; v <= yTop + 1e-9; v += yStep) {
      el("line", { x1: pad.l, x2: W - pad.r, y1: Y(v), y2: Y(v), stroke: "#E3E6EA" }, axes);
      el("text", { x: pad.l - 5, y: Y(v) + 4, "text-anchor": "end" }, axes).textContent = +v.toPrecision(3);
    }
    for (let t = 0; t <= tMax + 1e-9; t += xStep) {
      el("line", { x1: X(t), x2: X(t), y1: H - pad.b, y2: H - pad.b + 4, stroke: "#333333" }, axes);
      el("text", { x: X(t), y: H - pad.b + 15, "text-anchor": "middle" }, axes).textContent = +t.toPrecision(3);
    }
    el("line", { x1: pad.l, x2: W - pad.r, y1: H - pad.b, y2: H - pad.b, stroke: "#333333" }, axes);
    el("line", { x1: pad.l, x2: pad.l, y1: pad.t, y2: H - pad.b, stroke: "#333333" }, axes);
    el("text", { x: W - pad.r, y: H - 3, "text-anchor": "end" }, axes).textContent = "race time [s]";
    el("text", { x: 12, y: pad.t + (H - pad.t - pad.b) / 2, "text-anchor": "middle",
                 transform: `rotate(-90 12 ${pad.t + (H - pad.t - pad.b) / 2})` }, axes).textContent = "solve [ms]";
    if (!model) return;
    for (const a of model.agents) {
      const p = series.get(a.id) || [];
      if (!p.length) continue;
      const g = el("g", { "data-series": a.id, "data-points": p.length }, svg);
      el("polyline", { points: p.map((q) => `${X(q.t).toFixed(1)},${Y(q.ms).toFixed(1)}`).join(" "),
                       fill: "none", stroke: a.color, "stroke-width": 1.5, "stroke-linejoin": "round" }, g);
      const dots = p.length <= 150;  // a dot per point until they would merge into a line
      for (const q of p) {
        if (q.fallback) {
          const x = X(q.t), y = Y(q.ms);
          el("path", { d: `M${x},${y - 6} L${x + 5},${y + 4} L${x - 5},${y + 4}Z`, fill: "#FFFFFF",
                       stroke: a.color, "stroke-width": 2 }, g);
        } else if (dots) {
          el("circle", { cx: X(q.t), cy: Y(q.ms), r: 2, fill: a.color }, g);
        }
      }
    }
  }
}
