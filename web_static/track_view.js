// The race drawn in SVG, in metres: the track with its start and finish lines, every agent with
// its trail, its planned horizon and (optionally) what planners predicted for the others, and the
// incidents: collisions (red cross, a ring while it happens), off-track (black dashed ring) and
// fallbacks (amber ring).
import { HIGHLIGHT } from "./colors.js";
import { el, clear, pts } from "./svg.js";

export class TrackView {
  constructor(svg) {
    this.svg = svg;
    this.showPredictions = false;
    this.follow = false;  // zoom to the pack instead of the whole track
  }

  // The whole track, or a window around the agents (at least 8 m, the track's aspect).
  frameView(frame) {
    let box = this.viewBox;
    const xs = frame ? Object.values(frame.states) : [];
    if (this.follow && xs.length) {
      const px = xs.map((x) => x[0]), py = xs.map((x) => -x[1]);
      const cx = (Math.min(...px) + Math.max(...px)) / 2, cy = (Math.min(...py) + Math.max(...py)) / 2;
      const aspect = this.viewBox[2] / this.viewBox[3];
      let w = Math.max(8, Math.max(...px) - Math.min(...px) + 5);
      let h = Math.max(8 / aspect, Math.max(...py) - Math.min(...py) + 5);
      if (w / h < aspect) w = h * aspect; else h = w / aspect;
      box = [cx - w / 2, cy - h / 2, w, h];
    }
    // Agent labels keep about the same size on screen at every zoom.
    this.labelSize = Math.min(0.6, Math.max(0.2, box[2] / 40));
    const text = box.map((v) => v.toFixed(3)).join(" ");
    if (this.svg.getAttribute("viewBox") !== text) this.svg.setAttribute("viewBox", text);
  }

  setTrack(track) {
    this.track = track;
    const svg = this.svg;
    clear(svg);
    const [xmin, ymin, xmax, ymax] = track.bbox;
    const m = 1.2;
    this.viewBox = [xmin - m, -ymax - m, xmax - xmin + 2 * m, ymax - ymin + 2 * m];
    svg.setAttribute("viewBox", this.viewBox.map((v) => v.toFixed(3)).join(" "));
    svg.setAttribute("preserveAspectRatio", "xMidYMid meet");
    const g = el("g", { "data-layer": "track" }, svg);
    const outline = track.closed
      ? `M${pts(track.left)}Z M${pts(track.right.slice().reverse())}Z`
      : `M${pts(track.left)} L${pts(track.right.slice().reverse())}Z`;
    el("path", { d: outline, fill: "#DCE0E5", "fill-rule": "evenodd", stroke: "none" }, g);
    for (const edge of [track.left, track.right]) {
      el("polyline", { points: pts(edge), fill: "none", stroke: "#5B6470", "stroke-width": 2,
                       "vector-effect": "non-scaling-stroke" }, g);
    }
    el("polyline", { points: pts(track.center), fill: "none", stroke: "#FFFFFF",
                     "stroke-width": 1.5, "stroke-dasharray": "6 6",
                     "vector-effect": "non-scaling-stroke" }, g);
    const same = Math.hypot(track.start.left[0] - track.finish.left[0],
                            track.start.left[1] - track.finish.left[1]) < 1e-3;
    const lines = same ? [["start / finish", track.finish, HIGHLIGHT.finish]]
      : [["start", track.start, HIGHLIGHT.start], ["finish", track.finish, HIGHLIGHT.finish]];
    this.trackLabels = [];  // boxes the agents' labels keep clear of
    for (const [label, line, color] of lines) {
      el("line", { x1: line.left[0], y1: -line.left[1], x2: line.right[0], y2: -line.right[1],
                   stroke: color, "stroke-width": 5, "vector-effect": "non-scaling-stroke",
                   "data-line": label }, g);
      const [lx, ly] = line.left;
      const [rx, ry] = line.right;
      // The label just beyond the left end, away from the track.
      const dx = lx - rx, dy = ly - ry, d = Math.hypot(dx, dy) || 1;
      const tx = lx + (dx / d) * 0.35, ty = -(ly + (dy / d) * 0.35), tw = label.length * 0.33;
      this.trackLabels.push([tx - tw / 2, ty - 0.3, tx + tw / 2, ty + 0.3]);
      el("text", { x: tx, y: ty, "font-size": 0.55,
                   "font-family": "system-ui, sans-serif", "font-weight": 600, fill: color,
                   "text-anchor": "middle", "dominant-baseline": "middle" }, g).textContent = label;
    }
    this.layers = {};
    for (const name of ["collisionsAll", "trails", "predictions", "plans", "agents", "flash"]) {
      this.layers[name] = el("g", { "data-layer": name }, svg);
    }
  }

  render(model, k) {
    if (!this.track || !model) return;
    const L = this.layers;
    for (const g of Object.values(L)) clear(g);
    const frame = model.frames[k];
    this.frameView(frame);
    for (const c of model.collisionsUpTo(k)) {
      const s = 0.22;
      el("path", { d: `M${c.x - s},${-c.y - s} L${c.x + s},${-c.y + s} M${c.x - s},${-c.y + s} L${c.x + s},${-c.y - s}`,
                   stroke: HIGHLIGHT.collision, "stroke-width": 2.5, "vector-effect": "non-scaling-stroke",
                   "data-collision": `${c.a}-${c.b}` }, L.collisionsAll);
    }
    if (!frame) return;
    for (const a of model.agents) {
      const trail = model.trail(a.id, k);
      if (trail.length > 1) {
        el("polyline", { points: pts(trail), fill: "none", stroke: a.color, "stroke-width": 2,
                         "stroke-opacity": 0.55, "stroke-linejoin": "round",
                         "vector-effect": "non-scaling-stroke", "data-trail": a.id,
                         "data-points": trail.length }, L.trails);
      }
      const x = frame.states[a.id];
      if (!x) continue;
      const plan = frame.plans[a.id];
      if (plan && plan.states && plan.states.length > 1) {
        const p = plan.states.map((s) => [s[0], s[1]]);
        el("polyline", { points: pts(p), fill: "none", stroke: a.color, "stroke-width": 3,
                         "stroke-dasharray": "5 3", "vector-effect": "non-scaling-stroke",
                         "data-plan": a.id }, L.plans);
        for (const q of p.slice(1)) {
          el("circle", { cx: q[0], cy: -q[1], r: 0.06, fill: a.color }, L.plans);
        }
      }
      if (this.showPredictions) {
        for (const [other, traj] of Object.entries(frame.joint[a.id] || {})) {
          const o = model.byId.get(other);
          if (!o || !traj.states) continue;
          el("polyline", { points: pts(traj.states.map((s) => [s[0], s[1]])), fill: "none",
                           stroke: a.color, "stroke-width": 2, "stroke-dasharray": "2 3", "stroke-opacity": 0.8,
                           "vector-effect": "non-scaling-stroke", "data-prediction": `${a.id}->${other}` },
             L.predictions);
        }
      }
    }
    const placed = [...this.trackLabels];  // label boxes [x0, y0, x1, y1] in SVG units, so labels do not overlap
    for (const a of model.agents) {
      const x = frame.states[a.id];
      if (!x) continue;
      const g = el("g", { "data-agent": a.id, transform: `translate(${x[0].toFixed(3)},${(-x[1]).toFixed(3)})` },
                   L.agents);
      const r = Math.max(a.radius, 0.18);
      const status = frame.status[a.id] || "";
      if (status && status !== "solved") {
        el("circle", { r: r + 0.22, fill: "none", stroke: HIGHLIGHT.fallback, "stroke-width": 4,
                       "vector-effect": "non-scaling-stroke", "data-fallback": status }, g);
      }
      if (frame.offtrack.includes(a.id)) {
        el("circle", { r: r + 0.12, fill: "none", stroke: HIGHLIGHT.offtrack, "stroke-width": 2,
                       "stroke-dasharray": "3 2", "vector-effect": "non-scaling-stroke",
                       "data-offtrack": a.id }, g);
      }
      el("circle", { r, fill: a.color, stroke: "#FFFFFF", "stroke-width": 1.5,
                     "vector-effect": "non-scaling-stroke" }, g);
      const heading = a.model === "dubins" ? x[3] : (x[5] ?? 0);
      el("line", { x1: 0, y1: 0, x2: (r + 0.2) * Math.cos(heading), y2: -(r + 0.2) * Math.sin(heading),
                   stroke: "#111111", "stroke-width": 2, "vector-effect": "non-scaling-stroke" }, g);
      const fs = this.labelSize;
      const [lx, ly] = labelSpot(placed, x[0], -x[1], r, a.id.length * 0.6 * fs, fs);
      const label = el("text", { x: lx, y: ly, "font-size": fs,
                                 "font-family": "system-ui, sans-serif", "font-weight": 700,
                                 fill: a.color, stroke: "#FFFFFF", "stroke-width": fs * 0.24,
                                 "paint-order": "stroke" }, g);
      label.textContent = a.id;
    }
    for (const c of frame.collisions) {
      el("circle", { cx: c.x, cy: -c.y, r: 0.6, fill: HIGHLIGHT.collision, "fill-opacity": 0.2,
                     stroke: HIGHLIGHT.collision, "stroke-width": 3, "vector-effect": "non-scaling-stroke",
                     class: "pulse" }, L.flash);
    }
  }

  // A standalone SVG file of what is drawn, with a legend and a title.
  exportSvg(model, k, title) {
    // Always the whole track, whatever the page is zoomed to.
    const follow = this.follow;
    this.follow = false;
    this.render(model, k);
    const clone = this.svg.cloneNode(true);
    this.follow = follow;
    this.render(model, k);
    const [x0, y0, w, h] = this.viewBox;
    const legendW = 10;
    clone.setAttribute("xmlns", "http://www.w3.org/2000/svg");
    clone.setAttribute("viewBox", `${x0} ${y0 - 1.2} ${w + legendW} ${h + 1.2}`);
    clone.setAttribute("width", String(Math.round((w + legendW) * 30)));
    clone.setAttribute("height", String(Math.round((h + 1.2) * 30)));
    clone.removeAttribute("class");
    clone.removeAttribute("style");
    for (const n of clone.querySelectorAll(".pulse")) n.removeAttribute("class");
    const bg = el("rect", { x: x0, y: y0 - 1.2, width: w + legendW, height: h + 1.2, fill: "#FFFFFF" });
    clone.insertBefore(bg, clone.firstChild);
    const font = "system-ui, sans-serif";
    el("text", { x: x0 + 0.3, y: y0 - 0.4, "font-size": 0.6, "font-family": font, "font-weight": 700,
                 fill: "#111111" }, clone).textContent = title;
    const lg = el("g", {}, clone);
    const lx = x0 + w + 0.4;
    let ly = y0 + 0.6;
    for (const a of model.agents) {
      el("rect", { x: lx, y: ly - 0.35, width: 0.5, height: 0.5, fill: a.color }, lg);
      el("text", { x: lx + 0.7, y: ly, "font-size": 0.45, "font-family": font, fill: "#111111" }, lg)
        .textContent = `${a.index}: ${a.id} (${a.planner}, ${a.vMax} m/s)`;
      ly += 0.75;
    }
    ly += 0.3;
    for (const [label, color] of [["collision", HIGHLIGHT.collision], ["start line", HIGHLIGHT.start],
                                  ["finish line", HIGHLIGHT.finish], ["fallback plan", HIGHLIGHT.fallback]]) {
      el("rect", { x: lx, y: ly - 0.3, width: 0.5, height: 0.4, fill: color }, lg);
      el("text", { x: lx + 0.7, y: ly, "font-size": 0.4, "font-family": font, fill: "#111111" }, lg)
        .textContent = label;
      ly += 0.6;
    }
    return `<?xml version="1.0" encoding="UTF-8"?>\n${new XMLSerializer().serializeToString(clone)}\n`;
  }
}

// The first of a few spots around an agent where its label overlaps no label placed before
// (right-above, right-below, left-above, left-below, then further out); relative to the agent.
function labelSpot(placed, cx, cy, r, w, h) {
  const d = r + 0.12;
  const spots = [[d, -d], [d, d + h * 0.8], [-d - w, -d], [-d - w, d + h * 0.8],
                 [d, -d - h], [d, d + h * 1.8], [-d - w, -d - h], [-d - w, d + h * 1.8]];
  for (const [dx, dy] of spots) {
    const box = [cx + dx, cy + dy - h, cx + dx + w, cy + dy];
    if (!placed.some((b) => box[0] < b[2] && b[0] < box[2] && box[1] < b[3] && b[1] < box[3])) {
      placed.push(box);
      return [dx, dy];
    }
  }
  placed.push([cx + d, cy - d - h, cx + d + w, cy - d]);
  return [d, -d];
}
