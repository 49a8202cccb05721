// The dashboard: wires the controls to the daemon's API and draws the race being watched (live
// from the WebSocket) or replayed (from the recorded log, with a time slider).
import { api, hasToken, RaceWatcher, recordAsMessage, setToken } from "./api.js";
import { agentColor } from "./colors.js";
import { esc, EventList, fmt, renderLeaderboard, renderLegend } from "./panels.js";
import { RaceModel, splitRuns } from "./race_model.js";
import { SolvePlot } from "./solve_plot.js";
import { TrackGeometry } from "./track.js";
import { TrackView } from "./track_view.js";

const $ = (id) => document.getElementById(id);

const app = {
  info: null,
  tracks: new Map(),       // name -> TrackGeometry
  trackList: [],
  races: [],
  raceId: null,
  race: null,              // GET /races/{id}
  model: null,             // the live model
  watcher: null,
  mode: "live",            // or "replay"
  replay: { model: null, runs: [], k: 0, playing: false, raf: 0 },
  connected: null,
  renderQueued: false,
};

const trackView = new TrackView($("track-view"));
const plot = new SolvePlot($("solve-plot"));
const eventList = new EventList($("events"));

// ---- errors and the connection ----

function showError(message) {
  $("error-text").textContent = message;
  $("error").hidden = false;
}
function clearError() { $("error").hidden = true; }
$("error-close").addEventListener("click", clearError);

function setConnection(ok, detail) {
  const badge = $("conn");
  if (ok) {
    badge.dataset.state = "ok";
    badge.textContent = `daemon ${app.info?.version ?? ""} · ${app.info?.workers ?? "?"} workers`;
    if (app.connected === false) clearError();
  } else {
    badge.dataset.state = "down";
    badge.textContent = "daemon unreachable";
    showError(`${detail} Retrying every 3 s.`);
  }
  app.connected = ok;
}

// Runs an action and shows what went wrong instead of throwing.
async function attempt(what, fn) {
  try {
    return await fn();
  } catch (e) {
    if (e.unreachable) setConnection(false, e.message);
    else showError(`${what}: ${e.message}`);
    return undefined;
  }
}

// Set once connect() got past the token: the page is running (polling, watching).
let started = false;

async function connect() {
  try {
    app.info = await api.info();  // open even when the daemon protects reads
  } catch (e) {
    setConnection(false, e.message);
    setTimeout(connect, 3000);
    return;
  }
  // A daemon off loopback wants a bearer token on every change (creating, simulating); one that
  // protects reads wants it before anything can be shown.
  $("token-form").hidden = !app.info.token_required;
  if (app.info.reads_protected && !hasToken()) {
    setConnection(true);
    showError("This daemon protects reads: enter its bearer token at the top right to watch races.");
    return;  // the token form calls connect() again
  }
  try {
    const t = await api.tracks();
    app.trackList = t.tracks;
    setConnection(true);
  } catch (e) {
    if (e.status === 401) {
      showError("The daemon refused the token: enter the right one at the top right.");
      return;
    }
    setConnection(false, e.message);
    setTimeout(connect, 3000);
    return;
  }
  started = true;
  fillForm();
  if (app.info.token_required && !hasToken()) {
    showError("This daemon wants a bearer token for changes: enter it at the top right (watching works without).");
  }
  await refreshRaces();
  const wanted = new URLSearchParams(location.hash.slice(1)).get("race");
  const first = wanted || (app.races.some((r) => r.race_id === "demo") ? "demo" : app.races[0]?.race_id);
  if (first) await watchRace(first);
  setInterval(poll, 3000);
}

async function poll() {
  try {
    const list = await api.races();
    if (app.connected !== true) {
      app.info = await api.info();
      setConnection(true);
    }
    app.races = list.races;
    renderRaceList();
  } catch (e) {
    if (e.unreachable) setConnection(false, e.message);
  }
}

async function refreshRaces() {
  const list = await attempt("Listing races", () => api.races());
  if (!list) return;
  app.races = list.races;
  renderRaceList();
}

function renderRaceList() {
  const sel = $("race-select");
  const keep = sel.value;
  const html = app.races.map((r) => {
    const label = `${r.race_id} · ${r.track} · ${r.agents.join(", ")} · ${r.simulation}` +
      (r.plans_served ? ` · ${r.plans_served} plans` : "");
    return `<option value="${esc(r.race_id)}">${esc(label)}</option>`;
  }).join("");
  if (sel.dataset.html !== html) {
    sel.innerHTML = html;
    sel.dataset.html = html;
  }
  const ids = new Set(app.races.map((r) => r.race_id));
  sel.value = ids.has(app.raceId) ? app.raceId : ids.has(keep) ? keep : "";
}

// ---- the new-race form ----

function fillForm() {
  const ts = $("track-select");
  ts.innerHTML = app.trackList.map((t) =>
    `<option value="${esc(t.name)}">${esc(t.name)} (${t.closed ? "closed" : "open"}, ${t.length.toFixed(1)} m)</option>`).join("");
  ts.value = app.trackList.some((t) => t.name === "hairpin") ? "hairpin" : app.trackList[0]?.name;
  $("agent-count").max = app.info.limits.max_agents;
  renderAgentRows();
}

function renderAgentRows() {
  const body = $("agent-rows");
  const max = app.info?.limits.max_agents ?? 10;
  const n = Math.max(1, Math.min(max, Number($("agent-count").value) || 1));
  const model = $("model-select").value;
  const defaultV = app.info?.models[model]?.defaults.v_max ?? 2.5;
  const old = [...body.rows].map((r) => ({
    id: r.querySelector(".a-id").value, planner: r.querySelector(".a-planner").value,
    v: r.querySelector(".a-v").value,
  }));
  const planners = app.info?.planners ?? ["rapid", "reactive", "seibr"];
  body.innerHTML = "";
  for (let i = 0; i < n; i++) {
    const o = old[i] || {
      id: `car${i + 1}`, planner: i === 0 ? "rapid" : "reactive",
      v: model === "dubins" ? (i === 0 ? 2.4 : 2.5) : defaultV,
    };
    const tr = document.createElement("tr");
    tr.innerHTML = `<td><span class="swatch" style="background:${agentColor(i)}"></span></td>
      <td><input class="a-id" type="text" value="${esc(o.id)}" pattern="[A-Za-z0-9_\\-]{1,64}" required aria-label="agent ${i + 1} id"></td>
      <td><select class="a-planner" aria-label="agent ${i + 1} planner">${planners.map((p) =>
        `<option${p === o.planner ? " selected" : ""}>${esc(p)}</option>`).join("")}</select></td>
      <td><input class="a-v" type="number" min="0.1" max="${app.info?.limits.max_speed ?? 20}" step="0.1" value="${esc(o.v)}" required aria-label="agent ${i + 1} v_max"></td>`;
    body.appendChild(tr);
  }
}
$("token-form").addEventListener("submit", (ev) => {
  ev.preventDefault();
  setToken($("token").value.trim());
  $("token").value = "";
  clearError();
  if (!started) connect();  // a daemon that protects reads: now the page can start
});
$("agent-count").addEventListener("input", renderAgentRows);
$("model-select").addEventListener("change", renderAgentRows);

$("new-race").addEventListener("submit", async (ev) => {
  ev.preventDefault();
  const model = $("model-select").value;
  const agents = [...$("agent-rows").rows].map((r) => ({
    id: r.querySelector(".a-id").value.trim(), model,
    planner: r.querySelector(".a-planner").value, v_max: Number(r.querySelector(".a-v").value),
  }));
  const ids = new Set(agents.map((a) => a.id));
  if (ids.size !== agents.length) { showError("Creating the race: every agent needs its own id."); return; }
  const created = await attempt("Creating the race", () =>
    api.createRace({ track: $("track-select").value, agents }));
  if (!created) return;
  clearError();
  await refreshRaces();
  await watchRace(created.race_id);
});

// ---- watching ----

async function trackGeometry(name) {
  if (!app.tracks.has(name)) app.tracks.set(name, new TrackGeometry(await api.track(name)));
  return app.tracks.get(name);
}

async function watchRace(id) {
  const race = await attempt(`Watching race '${id}'`, () => api.race(id));
  if (!race) return;
  const track = await attempt(`Loading track '${race.track}'`, () => trackGeometry(race.track));
  if (!track) return;
  if (app.watcher) app.watcher.close();
  stopPlaying();
  app.raceId = id;
  app.race = race;
  app.model = new RaceModel(id, race, track);
  app.mode = "live";
  trackView.setTrack(track);
  history.replaceState(null, "", `#race=${encodeURIComponent(id)}`);
  $("race-title").textContent = `race ${id} · ${race.track}`;
  $("race-id").value = id;
  $("track-empty").hidden = true;
  renderLegend($("plot-legend"), app.model);
  const watcher = new RaceWatcher(id, {
    onMessage: (m) => { if (app.model?.raceId === id && app.model.apply(m)) scheduleRender(); },
    onStatus: (s) => {
      if (app.watcher !== watcher) return;
      $("mode-line").dataset.live = s.live ? "yes" : "no";
      app.liveStatus = s.live ? "live" : s.reconnecting ? "reconnecting…" : "not watching";
      if (s.error && s.error.code === "slow_consumer") app.liveStatus = "catching up…";
      scheduleRender();
    },
  });
  app.watcher = watcher;
  updateReplayControls();
  renderRaceList();
  scheduleRender();
  await attempt(`Watching race '${id}'`, () => watcher.start());
}

$("race-select").addEventListener("change", () => {
  const id = $("race-select").value;
  if (id && id !== app.raceId) watchRace(id);
});
$("watch-form").addEventListener("submit", (ev) => {
  ev.preventDefault();
  const id = $("race-id").value.trim();
  if (id) watchRace(id);
});

// ---- simulation controls ----

for (const b of document.querySelectorAll("[data-action]")) {
  b.addEventListener("click", async () => {
    if (!app.raceId) return;
    const action = b.dataset.action;
    const state = await attempt(`Simulation ${action}`, () =>
      api.simulate(app.raceId, action, $("realtime").checked));
    if (state && app.model) {
      app.model.simState = state.state;
      scheduleRender();
    }
  });
}

function updateButtons() {
  const s = app.model?.simState;
  const has = !!app.model && s !== "deleted";
  const enable = {
    start: has && s !== "running",
    pause: has && s === "running",
    step: has && (s === "idle" || s === "paused"),
    reset: has && (s !== "idle" || (app.model?.frames.length ?? 0) > 0),
    stop: has && (s === "running" || s === "paused"),
  };
  for (const b of document.querySelectorAll("[data-action]")) b.disabled = !enable[b.dataset.action];
  $("btn-start").textContent = s === "finished" || s === "stopped" ? "▶ Restart" : "▶ Start";
  $("btn-replay").disabled = !app.raceId;
}

// ---- replay ----

$("btn-replay").addEventListener("click", async () => {
  if (!app.raceId) return;
  const records = await attempt("Reading the race's log", () => api.log(app.raceId));
  if (!records) return;
  const runs = splitRuns(records.map(recordAsMessage));
  if (!runs.length) { showError(`Replay: race ${app.raceId} has nothing recorded yet.`); return; }
  app.replay.runs = runs;
  const sel = $("run-select");
  sel.innerHTML = runs.map((r, i) =>
    `<option value="${i}">${i + 1}: ${r.kind === "sim" ? "simulation" : "plan requests"}, ${r.count} ${r.kind === "sim" ? "steps" : "plans"}</option>`).join("");
  sel.value = String(runs.length - 1);
  $("run-label").hidden = runs.length < 2;
  loadRun(runs.length - 1);
});

function loadRun(i) {
  const run = app.replay.runs[i];
  const m = new RaceModel(app.raceId, app.race, app.model.track);
  for (const msg of run.messages) m.apply(msg);
  stopPlaying();
  app.replay.model = m;
  app.mode = "replay";
  const slider = $("slider");
  slider.max = String(Math.max(0, m.last));
  slider.value = slider.max;
  updateReplayControls();
  scheduleRender();
}
$("run-select").addEventListener("change", () => loadRun(Number($("run-select").value)));
$("slider").addEventListener("input", () => { stopPlaying(); scheduleRender(); });
$("btn-live").addEventListener("click", () => {
  stopPlaying();
  app.mode = "live";
  updateReplayControls();
  scheduleRender();
});
$("btn-play").addEventListener("click", () => (app.replay.playing ? stopPlaying() : startPlaying()));

function startPlaying() {
  const m = app.replay.model;
  if (!m) return;
  const slider = $("slider");
  if (Number(slider.value) >= m.last) slider.value = "0";
  const t0 = m.frames[Number(slider.value)]?.time ?? 0;
  const wall0 = performance.now();
  app.replay.playing = true;
  $("btn-play").textContent = "❚❚";
  const tick = (now) => {
    if (!app.replay.playing) return;
    const t = t0 + ((now - wall0) / 1000) * Number($("replay-speed").value);
    let k = Number(slider.value);
    while (k < m.last && m.frames[k + 1].time <= t) k++;
    slider.value = String(k);
    scheduleRender();
    if (k >= m.last) { stopPlaying(); return; }
    app.replay.raf = requestAnimationFrame(tick);
  };
  app.replay.raf = requestAnimationFrame(tick);
}

function stopPlaying() {
  app.replay.playing = false;
  cancelAnimationFrame(app.replay.raf);
  $("btn-play").textContent = "▶";
}

function updateReplayControls() {
  const replay = app.mode === "replay";
  $("replay-controls").hidden = !replay;
  $("btn-live").hidden = !replay;
}

// ---- export ----

function download(name, type, text) {
  const url = URL.createObjectURL(new Blob([text], { type }));
  const a = document.createElement("a");
  a.href = url;
  a.download = name;
  document.body.appendChild(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(url), 5000);
}

$("btn-export-svg").addEventListener("click", () => {
  const { model, k } = current();
  if (!model) return;
  const t = model.frames[k]?.time ?? 0;
  const title = `RAPID race ${model.raceId} on ${model.track.name}, t = ${t.toFixed(1)} s`;
  download(`rapid-${model.raceId}-t${t.toFixed(1)}.svg`, "image/svg+xml", trackView.exportSvg(model, k, title));
});
$("btn-export-json").addEventListener("click", () => {
  const { model } = current();
  if (!model) return;
  download(`rapid-${model.raceId}.json`, "application/json", JSON.stringify(model.toJSON(), null, 1));
});
$("follow").addEventListener("change", () => {
  trackView.follow = $("follow").checked;
  scheduleRender();
});
$("show-predictions").addEventListener("change", () => {
  trackView.showPredictions = $("show-predictions").checked;
  scheduleRender();
});

// ---- drawing ----

function current() {
  if (app.mode === "replay" && app.replay.model) {
    return { model: app.replay.model, k: Number($("slider").value) };
  }
  return { model: app.model, k: app.model ? app.model.last : 0 };
}

function scheduleRender() {
  if (app.renderQueued) return;
  app.renderQueued = true;
  requestAnimationFrame(() => {
    app.renderQueued = false;
    render();
  });
}

function render() {
  updateButtons();
  const { model, k } = current();
  if (!model) return;
  trackView.render(model, k);
  plot.render(model, k);
  renderLeaderboard($("leaderboard"), model, k);
  eventList.render(model, k, app.mode);
  const f = model.frames[k];
  $("sim-state").textContent = app.mode === "replay" ? `${app.model.simState} (replaying)` : model.simState;
  $("sim-step").textContent = f ? String(f.step) : "–";
  $("sim-time").textContent = f ? f.time.toFixed(1) : "–";
  const active = f ? model.agents.filter((a) => model.isAlphaActive(f.alpha[a.id])) : [];
  const al = $("alpha-line");
  al.className = active.length ? "alpha-on" : "";
  al.textContent = !f || !Object.keys(f.alpha).length ? "alpha –"
    : active.length ? `alpha active: ${active.map((a) => `${a.id} ${fmt(f.alpha[a.id], 2)}`).join(", ")}`
      : "alpha inactive (agents apart)";
  const driven = model.mode === "plan" ? "driven from outside (plan requests) · " : "";
  $("mode-line").textContent = app.mode === "replay"
    ? `${driven}replay of the recorded log, frame ${k} / ${model.last}`
    : `${driven}${app.liveStatus ?? ""}`;
  $("mode-line").dataset.mode = model.mode ?? "";
  if (app.mode === "replay") $("slider-time").textContent = `t = ${(f?.time ?? 0).toFixed(1)} s`;
}

window.addEventListener("resize", scheduleRender);
connect();
