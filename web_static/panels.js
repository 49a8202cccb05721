// The panels beside the track: the leader board, the incident list, the plot's legend.

export const esc = (s) => String(s).replace(/[&<>"']/g, (c) => `&#${c.charCodeAt(0)};`);
export const fmt = (v, digits = 2) => (typeof v === "number" && Number.isFinite(v) ? v.toFixed(digits) : "–");

// The plan statuses of docs/api.md, short enough for the board (the full one is the tooltip).
const SHORT_STATUS = {
  solved: "solved", solved_relaxed: "relaxed", fallback_iterate: "fb iterate",
  fallback_shifted: "fb shifted", fallback_brake: "fb brake", error: "error",
};
const inc = (n, what) => `<span class="${n ? "nz" : ""}" title="${n} ${what}">${n}</span>`;

export function renderLeaderboard(body, model, k) {
  const rows = model.leaderboard(k);
  const html = rows.map((r) => {
    const a = r.agent;
    if (r.empty) {
      return `<tr data-agent="${esc(a.id)}"><td>${r.position}</td><td><span class="swatch" style="background:${a.color}"></span> ${esc(a.id)}</td><td colspan="6" class="small">no snapshot yet</td></tr>`;
    }
    const gap = r.position === 1 ? "leader"
      : r.gapS !== null && r.gapS !== undefined
        ? `+${fmt(r.gapS, 2)} s${r.gapM ? `<div class="planner">${fmt(r.gapM, 1)} m</div>` : ""}`
        : r.gapM !== null ? `+${fmt(r.gapM, 1)} m` : "–";
    const fb = r.status && r.status !== "solved";
    // A finisher no longer plans: its finish time says more than its last plan.
    const plan = r.finishTime !== undefined ? `<span class="tag fin" title="finished at ${fmt(r.finishTime, 3)} s">fin ${fmt(r.finishTime, 2)} s</span>`
      : !r.status ? "–"
        : `<span class="tag${fb ? " fb" : ""}" title="${esc(r.status)}${r.reason && r.reason !== "none" ? `: ${esc(r.reason)}` : ""}">${esc(SHORT_STATUS[r.status] ?? r.status)}</span>`;
    const alpha = r.alpha === null || r.alpha === undefined ? "–"
      : model.isAlphaActive(r.alpha) ? `<span class="tag alpha">${fmt(r.alpha, 2)}</span>` : fmt(r.alpha, 2);
    const cls = r.collidingNow ? "flash-coll" : r.offtrackNow ? "flash-off" : "";
    const c = r.counts;
    return `<tr data-agent="${esc(a.id)}" data-position="${r.position}" class="${cls}">
      <td>${r.position}</td>
      <td><span class="swatch" style="background:${a.color}"></span> <b>${esc(a.id)}</b><div class="planner" title="planner ${esc(a.planner)}, v_max ${fmt(a.vMax, 2)} m/s">${esc(a.planner)} · ${fmt(a.vMax, 1)}</div></td>
      <td class="num" data-progress>${fmt(r.s, 1)}</td>
      <td class="num">${gap}</td>
      <td class="num">${fmt(r.speed, 2)}</td>
      <td>${alpha}</td>
      <td>${plan}</td>
      <td class="num inc">${inc(c.collisions, "collisions")} ${inc(c.offtrack, "off-track steps")} ${inc(c.fallbacks, "fallbacks")}</td></tr>`;
  }).join("");
  if (body.dataset.html !== html) { body.innerHTML = html; body.dataset.html = html; }
}

// The incident list: redrawn when the race, the run, the mode, the frame shown or an event
// changes; live, the entries that are new since the last drawing flash once.
export class EventList {
  constructor(list) {
    this.list = list;
    this.key = null;
    this.shown = 0;
  }

  render(model, k, mode) {
    const events = model.eventsUpTo(k);
    const prefix = `${model.raceId}/${model.runStartSeq}/${mode}/`;
    const key = `${prefix}${events.length}/${model.eventVersion}`;
    if (key === this.key) return;
    const sameList = this.key?.startsWith(prefix);
    this.key = key;
    if (!sameList || mode === "replay") this.shown = events.length;
    const fresh = events.length - this.shown;
    this.list.innerHTML = events.slice(-200).reverse().map((e, i) =>
      `<li data-kind="${e.kind}" class="${i < fresh ? "new" : ""}"><span class="t">${e.time.toFixed(1)} s</span><span class="kind">${e.kind}</span><span>${esc(e.text)}</span></li>`).join("") ||
      `<li class="small">No collisions, off-track steps or fallbacks${model.frames.length ? " so far" : ""}.</li>`;
    this.shown = events.length;
  }
}

export function renderLegend(node, model) {
  node.innerHTML = model.agents.map((a) =>
    `<span><span class="swatch" style="background:${a.color}"></span> ${esc(a.id)} (${esc(a.planner)})</span>`).join("") +
    `<span>△ fallback</span>`;
}
