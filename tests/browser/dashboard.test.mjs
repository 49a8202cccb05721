// The dashboard in a real browser against a real daemon: a live simulated race (agents move along
// the track, the solve-time plot gains points, the leader board updates, pause / step / reset), a
// race made with the form and run to its finish, a race driven from outside through POST /plan,
// the replay of a finished race with the time slider, SVG and JSON export, and what the page says
// when the daemon goes away. Any console error or page error fails the test it happens in.
import assert from "node:assert/strict";
import fs from "node:fs";
import path from "node:path";
import { after, before, test } from "node:test";
import { api, ARTIFACTS, screenshot, startBrowser, startDaemon } from "./harness.mjs";

let daemon, browser, page;
const tracks = new Map();

before(async () => {
  fs.rmSync(ARTIFACTS, { recursive: true, force: true });
  fs.mkdirSync(ARTIFACTS, { recursive: true });
  daemon = await startDaemon();
  browser = await startBrowser();
  page = browser.page;
});

after(async () => {
  await browser?.close();
  await daemon?.stop();
});

function noProblems() {
  const p = browser.problems.splice(0);
  assert.deepEqual(p, [], `the page logged errors:\n${p.join("\n")}`);
}

async function track(name) {
  if (!tracks.has(name)) tracks.set(name, await api(daemon.base, "GET", `/tracks/${name}`));
  return tracks.get(name);
}

// Distance from p to the centerline, and the larger half-width there.
function nearCenterline(t, p) {
  let best = Infinity, w = 0;
  t.centerline.forEach(([x, y], i) => {
    const d = Math.hypot(p[0] - x, p[1] - y);
    if (d < best) { best = d; w = Math.max(t.w_left[i], t.w_right[i]); }
  });
  return { d: best, w };
}

async function view(page) {
  return page.evaluate(() => {
    const agents = {};
    for (const g of document.querySelectorAll("#track-view [data-agent]")) {
      const m = /translate\(([-\d.e]+),([-\d.e]+)\)/.exec(g.getAttribute("transform"));
      agents[g.dataset.agent] = [Number(m[1]), -Number(m[2])];
    }
    const rows = [...document.querySelectorAll("#leaderboard tr[data-agent]")].map((tr) => ({
      id: tr.dataset.agent,
      position: Number(tr.dataset.position),
      progress: Number(tr.querySelector("[data-progress]")?.textContent),
      text: tr.textContent.replace(/\s+/g, " ").trim(),
    }));
    const trails = {};
    for (const t of document.querySelectorAll("#track-view [data-trail]")) trails[t.dataset.trail] = Number(t.dataset.points);
    return {
      agents, rows, trails,
      plans: [...document.querySelectorAll("#track-view [data-plan]")].map((p) => p.dataset.plan),
      points: Number(document.querySelector("#solve-plot").dataset.points),
      step: Number(document.querySelector("#sim-step").textContent),
      time: Number(document.querySelector("#sim-time").textContent),
      state: document.querySelector("#sim-state").textContent,
      mode: document.querySelector("#mode-line").textContent,
      alpha: document.querySelector("#alpha-line").textContent,
    };
  });
}

// Each test can run on its own (--test-name-pattern): load the page if no earlier test did.
async function loaded() {
  if (!page.url().startsWith(daemon.base)) await page.goto(`${daemon.base}/`);
  await page.waitForSelector('#conn[data-state="ok"]');
}

const waitFor = (fn, arg, timeout = 30000) => page.waitForFunction(fn, arg, { timeout, polling: 100 });
const waitStep = (n, timeout) => waitFor((k) => Number(document.querySelector("#sim-step").textContent) >= k, n, timeout);
const waitState = (s, timeout) => waitFor((x) => document.querySelector("#sim-state").textContent === x, s, timeout);

// Per agent [collisions, off-track steps, fallbacks]: as the board shows them, as the result has them.
const incidents = (page) => page.$$eval("#leaderboard tr[data-agent]", (rows) => Object.fromEntries(rows.map((r) =>
  [r.dataset.agent, [...r.querySelectorAll("td.inc span")].map((s) => Number(s.textContent))])));
const boardCounts = (result) => Object.fromEntries(result.agents.map((a, i) =>
  [a.id, [a.collisions, result.offtrack_steps[i], result.fallbacks[i]]]));

let ovalRace = null;

test("a live simulated race: agents move along the track, the plot gains points, the board updates", async () => {
  await page.goto(`${daemon.base}/`);
  await page.waitForSelector('#conn[data-state="ok"]');
  await waitFor(() => document.querySelector("#race-title").textContent.includes("demo"));
  await page.waitForSelector('#leaderboard tr[data-agent="rapid"]');
  await page.waitForSelector('#track-view [data-line="start"]', { state: "attached" });
  await page.waitForSelector('#track-view [data-line="finish"]', { state: "attached" });
  await screenshot(page, "01-loaded");

  await page.click("#btn-start");
  await waitStep(8);
  const a = await view(page);
  await waitStep(a.step + 12);
  const b = await view(page);
  const hairpin = await track("hairpin");
  for (const id of ["rapid", "reactive"]) {
    assert.ok(a.agents[id] && b.agents[id], `agent ${id} is drawn`);
    const moved = Math.hypot(b.agents[id][0] - a.agents[id][0], b.agents[id][1] - a.agents[id][1]);
    assert.ok(moved > 0.5, `${id} moved ${moved.toFixed(2)} m in ${b.step - a.step} steps`);
    for (const v of [a, b]) {
      const { d, w } = nearCenterline(hairpin, v.agents[id]);
      assert.ok(d < w + 0.3, `${id} at ${v.agents[id]} is on the track (${d.toFixed(2)} m from the centerline)`);
    }
    const pa = a.rows.find((r) => r.id === id).progress, pb = b.rows.find((r) => r.id === id).progress;
    assert.ok(pb > pa, `${id}'s progress on the board went ${pa} -> ${pb}`);
    assert.ok(b.trails[id] > a.trails[id], `${id}'s trail grew`);
  }
  assert.ok(b.points > a.points && a.points > 0, `the solve-time plot gained points: ${a.points} -> ${b.points}`);
  assert.deepEqual(b.rows.map((r) => r.position), [1, 2]);
  assert.ok(b.rows[0].progress >= b.rows[1].progress, "the board is in race order");
  assert.deepEqual([...b.plans].sort(), ["rapid", "reactive"], "both planned horizons are drawn");
  assert.match(b.alpha, /alpha/);
  await page.check("#show-predictions");
  await page.waitForSelector('#track-view [data-prediction="rapid->reactive"]', { state: "attached" });
  await screenshot(page, "02-live");
  await page.check("#follow");
  await waitFor(() => Number(document.querySelector("#track-view").getAttribute("viewBox").split(" ")[2]) < 12);
  await screenshot(page, "02-live-follow");
  await page.uncheck("#follow");
  await page.uncheck("#show-predictions");

  await page.click("#btn-pause");
  await waitState("paused");
  await page.waitForTimeout(300);  // a step in flight when pause arrived
  const paused = await view(page);
  await page.waitForTimeout(600);
  assert.equal((await view(page)).step, paused.step, "no steps while paused");
  await page.click("#btn-step");
  await waitStep(paused.step + 1);
  await page.waitForTimeout(400);
  assert.equal((await view(page)).step, paused.step + 1, "one step per Step");

  await page.click("#btn-reset");
  await waitState("idle");
  await waitFor(() => document.querySelector("#solve-plot").dataset.points === "0");
  const reset = await view(page);
  assert.equal(Object.keys(reset.agents).length, 0, "a reset race shows no snapshot");
  noProblems();
});

test("a race made with the form runs to its finish; the board ends in the daemon's order", async () => {
  await page.selectOption("#track-select", "oval");
  await page.fill("#agent-count", "3");
  await page.waitForSelector("#agent-rows tr:nth-child(3)");
  await page.selectOption("#agent-rows tr:nth-child(3) .a-planner", "reactive");
  await page.fill("#agent-rows tr:nth-child(3) .a-v", "2.3");
  await page.click("#create-race");
  await waitFor(() => /race r[0-9a-f]{12} · oval/.test(document.querySelector("#race-title").textContent));
  ovalRace = (await page.textContent("#race-title")).match(/r[0-9a-f]{12}/)[0];
  const def = await api(daemon.base, "GET", `/races/${ovalRace}`);
  assert.deepEqual(def.definition.agents.map((x) => [x.id, x.planner, x.v_max]),
                   [["car1", "rapid", 2.4], ["car2", "reactive", 2.5], ["car3", "reactive", 2.3]]);
  await page.waitForSelector('#track-view [data-line="start / finish"]', { state: "attached" });

  await page.uncheck("#realtime");
  await page.click("#btn-start");
  await waitStep(30, 60000);
  await screenshot(page, "03-oval-racing");
  await waitState("finished", 240000);
  const sim = await api(daemon.base, "GET", `/races/${ovalRace}/simulation`);
  assert.equal(sim.state, "finished");
  const ids = sim.result.agents.map((x) => x.id);
  await waitFor((n) => document.querySelectorAll("#leaderboard tr[data-agent]").length === n, ids.length);
  const v = await view(page);
  assert.deepEqual(v.rows.map((r) => r.id), sim.result.order.map((i) => ids[i]),
                   "the board's order is the simulation's final order");
  assert.deepEqual(await incidents(page), boardCounts(sim.result), "the board's incident counts are the result's");
  const finishedOnBoard = (await page.$$("#leaderboard .tag.fin")).length;
  assert.equal(finishedOnBoard, sim.result.finished.filter(Boolean).length, "every finisher is marked");
  assert.equal(v.points, sim.result.solve_ms.reduce((n, s) => n + s.count, 0),
               "one plot point per plan the simulation counted");
  await screenshot(page, "04-oval-finished");
  noProblems();
});

test("a race driven from outside through POST /plan is watched live and after a reload", async () => {
  const { race_id: id } = await api(daemon.base, "POST", "/races", {
    track: "hairpin",
    agents: [{ id: "ego", model: "dubins", v_max: 2.4, planner: "rapid" },
             { id: "opp", model: "dubins", v_max: 2.5, planner: "reactive" }],
  });
  await page.fill("#race-id", id);
  await page.click("#btn-watch");
  await waitFor((x) => document.querySelector("#race-title").textContent.includes(x), id);
  await waitFor(() => document.querySelector("#mode-line").textContent.includes("live"));

  // A client that trusts the plans: each agent moves to its own plan's next state.
  let states = { ego: [2.5, 0.35, 1.0, 0.0], opp: [1.3, -0.35, 1.0, 0.0] };
  const stamps = 30;
  let last = null;
  for (let k = 0; k < stamps; k++) {
    const next = {};
    for (const ego of ["ego", "opp"]) {
      const res = await api(daemon.base, "POST", `/races/${id}/plan`,
                            { stamp: +(k * 0.1).toFixed(1), states, ego });
      assert.equal(res.ego, ego);
      next[ego] = res.plans[ego].states[1];
      last = { ...last, [ego]: res };
    }
    if (k === stamps - 1) break;
    states = next;
  }
  await waitFor((n) => Number(document.querySelector("#solve-plot").dataset.points) === n, 2 * stamps);
  const v = await view(page);
  assert.match(v.mode, /driven from outside/);
  for (const agent of ["ego", "opp"]) {
    assert.ok(Math.hypot(v.agents[agent][0] - states[agent][0], v.agents[agent][1] - states[agent][1]) < 1e-3,
              `${agent} is drawn where the last request put it`);
    const row = v.rows.find((r) => r.id === agent);
    assert.ok(Math.abs(row.progress - last.ego.progress[agent].s) < 0.06, `${agent}'s progress is the daemon's`);
    assert.equal(v.trails[agent], stamps, `${agent}'s trail has one point per stamp`);
  }
  assert.ok(v.rows[0].progress >= v.rows[1].progress);
  assert.ok(v.plans.includes("ego") && v.plans.includes("opp"), "both horizons are drawn");
  await screenshot(page, "05-external-plans");

  await page.reload();
  await waitFor((x) => document.querySelector("#race-title").textContent.includes(x), id);
  await waitFor((n) => Number(document.querySelector("#solve-plot").dataset.points) === n, 2 * stamps);
  const again = await view(page);
  assert.deepEqual(again.agents, v.agents, "the reload rebuilt the same picture from the log");
  noProblems();
});

test("collisions, off-track steps and fallbacks are highlighted as they happen", async () => {
  // Two agents side by side 0.25 m apart (d_min 0.3) and a third aimed off the track: every
  // planner starts infeasible and brakes (fallback_brake), the pair collides, the third leaves.
  const { race_id: id } = await api(daemon.base, "POST", "/races", {
    track: "hairpin",
    agents: [
      { id: "a", model: "dubins", v_max: 2.5, planner: "reactive", initial_state: [1.0, 0.0, 2.0, 0.0] },
      { id: "b", model: "dubins", v_max: 2.5, planner: "reactive", initial_state: [1.0, 0.25, 2.0, 0.0] },
      { id: "c", model: "dubins", v_max: 2.5, planner: "rapid", initial_state: [1.0, -0.8, 2.5, -0.9] },
    ],
  });
  await loaded();
  await page.fill("#race-id", id);
  await page.click("#btn-watch");
  await waitFor((x) => document.querySelector("#race-title").textContent.includes(x), id);
  // After each step the picture must show exactly what the step's log record says happened.
  const seen = { collision: 0, offtrack: 0, fallback: 0 };
  let log = [];
  for (let k = 1; k <= 4; k++) {
    await page.click("#btn-step");
    await waitStep(k);
    log = (await api(daemon.base, "GET", `/races/${id}/log`)).filter((r) => r.kind === "sim_step");
    const r = log[log.length - 1];
    const fallbacks = Object.values(r.status).filter((st) => st !== "solved").length;
    await waitFor((n) => document.querySelectorAll("#track-view [data-fallback]").length === n, fallbacks, 5000);
    assert.equal((await page.$$("#track-view .pulse")).length, r.next.collisions.length, `step ${k}: a ring per collision now`);
    for (const c of r.next.collisions) assert.ok(await page.$(`#track-view [data-collision="${c.a}-${c.b}"]`));
    const off = await page.$$eval("#track-view [data-offtrack]", (e) => e.map((x) => x.dataset.offtrack));
    assert.deepEqual(off.sort(), [...r.next.offtrack].sort(), `step ${k}: off-track rings`);
    seen.collision += r.next.collisions.length;
    seen.offtrack += r.next.offtrack.length;
    seen.fallback += fallbacks;
    if (k === 1) await screenshot(page, "06-incidents");
  }
  for (const [k, n] of Object.entries(seen)) assert.ok(n > 0, `the scene made a ${k} (else this test tests nothing)`);
  const kinds = await page.$$eval("#events li[data-kind]", (li) => li.map((x) => x.dataset.kind));
  for (const k of ["collision", "offtrack", "fallback"]) assert.ok(kinds.includes(k), `a ${k} event is listed`);
  const { result } = await api(daemon.base, "POST", `/races/${id}/simulate`, { action: "stop" });
  await waitState("stopped");
  assert.deepEqual(await incidents(page), boardCounts(result),
                   "collisions, off-track steps and fallbacks on the board are the simulation's");
  noProblems();
});

test("a quadrotor race is drawn from its planar position and yaw", async () => {
  const { race_id: id } = await api(daemon.base, "POST", "/races", {
    track: "oval",
    agents: [{ id: "q1", model: "quadrotor", planner: "rapid" }, { id: "q2", model: "quadrotor", planner: "reactive" }],
  });
  await loaded();
  await page.fill("#race-id", id);
  await page.click("#btn-watch");
  await waitFor((x) => document.querySelector("#race-title").textContent.includes(x), id);
  for (let k = 1; k <= 5; k++) {
    await page.click("#btn-step");
    await waitStep(k);
  }
  const log = (await api(daemon.base, "GET", `/races/${id}/log`)).filter((r) => r.kind === "sim_step");
  const last = log[log.length - 1].next.states;
  const v = await view(page);
  for (const q of ["q1", "q2"]) {
    assert.ok(Math.hypot(v.agents[q][0] - last[q][0], v.agents[q][1] - last[q][1]) < 1e-3, `${q} is where the log has it`);
    assert.equal(v.trails[q], 6);
  }
  assert.equal(v.points, 10);
  await api(daemon.base, "POST", `/races/${id}/simulate`, { action: "stop" });
  noProblems();
});

test("reads on a 1366 x 768 laptop screen: nothing is cut off", async () => {
  await loaded();
  await page.waitForSelector("#leaderboard tr[data-agent]");
  await page.setViewportSize({ width: 1366, height: 768 });
  await page.waitForTimeout(300);
  await screenshot(page, "07-laptop-1366x768");
  assert.deepEqual(await cutOff(), []);
  if (ovalRace) {  // the widest board: three finishers
    await page.fill("#race-id", ovalRace);
    await page.click("#btn-watch");
    await waitFor(() => document.querySelectorAll("#leaderboard .tag.fin").length === 3);
    await screenshot(page, "07-laptop-1366x768-finished");
    assert.deepEqual(await cutOff(), []);
  }
  await page.setViewportSize({ width: 1440, height: 900 });
  noProblems();
});

const cutOff = () =>
  page.evaluate(() => {
    const out = [];
    for (const sel of [".leaderboard", "#solve-plot", ".status-strip", ".agents-table"]) {
      const e = document.querySelector(sel);
      const box = e.getBoundingClientRect(), parent = e.parentElement.getBoundingClientRect();
      if (box.right > parent.right + 1 || e.scrollWidth > e.clientWidth + 1) out.push(sel);
    }
    const svg = document.querySelector("#track-view").getBoundingClientRect();
    if (svg.width < 450 || svg.height < 350) out.push(`track view ${svg.width}x${svg.height}`);
    return out;
  });

test("a finished race replays from its log with the time slider", async () => {
  assert.ok(ovalRace, "the finished race of the form test");
  await page.selectOption("#race-select", ovalRace);
  await waitFor((x) => document.querySelector("#race-title").textContent.includes(x), ovalRace);
  await page.click("#btn-replay");
  await page.waitForSelector("#replay-controls:not([hidden])");
  const max = Number(await page.getAttribute("#slider", "max"));
  const end = await view(page);
  assert.ok(max > 50, `the replay has ${max + 1} frames`);
  const mid = Math.floor(max / 2);
  await page.$eval("#slider", (s, v) => { s.value = String(v); s.dispatchEvent(new Event("input")); }, mid);
  await waitFor((k) => document.querySelector("#mode-line").textContent.includes(`frame ${k} /`), mid);
  const v = await view(page);
  // Frame k > 0 is the snapshot that sim_step k - 1 led to.
  const log = await api(daemon.base, "GET", `/races/${ovalRace}/log`);
  const steps = log.filter((r) => r.kind === "sim_step");
  const firstRun = steps.findLastIndex((r) => r.step === 0);
  const record = steps.slice(firstRun).find((r) => r.step === mid - 1);
  for (const [agent, x] of Object.entries(record.next.states)) {
    assert.ok(Math.hypot(v.agents[agent][0] - x[0], v.agents[agent][1] - x[1]) < 1e-3,
              `${agent} is where the log has it at frame ${mid}`);
  }
  assert.ok(Math.abs(v.time - record.next.time) < 0.051, `time ${v.time} is the log's ${record.next.time}`);
  assert.ok(v.points < end.points && v.points > 0, "the plot shows the solves up to the slider");
  await screenshot(page, "08-replay-middle");
  await page.click("#btn-play");
  await waitFor((k) => Number(document.querySelector("#slider").value) > k + 5, mid);
  await page.click("#btn-play");
  noProblems();
});

test("export the race as SVG and JSON", async () => {
  const [svgDownload] = await Promise.all([page.waitForEvent("download"), page.click("#btn-export-svg")]);
  const svgPath = path.join(ARTIFACTS, "export.svg");
  await svgDownload.saveAs(svgPath);
  const svg = fs.readFileSync(svgPath, "utf8");
  assert.match(svg, /^<\?xml/);
  assert.match(svg, /<svg[^>]*xmlns="http:\/\/www.w3.org\/2000\/svg"/);
  for (const agent of ["car1", "car2", "car3"]) assert.ok(svg.includes(agent), `the SVG names ${agent}`);

  const [jsonDownload] = await Promise.all([page.waitForEvent("download"), page.click("#btn-export-json")]);
  const jsonPath = path.join(ARTIFACTS, "export.json");
  await jsonDownload.saveAs(jsonPath);
  const doc = JSON.parse(fs.readFileSync(jsonPath, "utf8"));
  assert.equal(doc.schema, "rapid.dashboard/1");
  assert.equal(doc.race_id, ovalRace);
  assert.equal(doc.definition.agents.length, 3);
  assert.ok(doc.frames.length > 50);
  assert.ok(doc.result && Array.isArray(doc.result.order), "the simulation's result is included");

  // The exported file on its own, as a reader would open it.
  const viewer = await browser.context.newPage();
  await viewer.goto(`file://${svgPath}`);
  await viewer.screenshot({ path: path.join(ARTIFACTS, "09-export-svg.png") });
  await viewer.close();
  noProblems();
});

test("a daemon that protects reads: the page asks for the token, then watches the race live", async () => {
  const TOKEN = "browser-t0ken";
  const guarded = await startDaemon(["--token", TOKEN, "--protect-reads", "--demo", "off"]);
  const p2 = await browser.context.newPage();
  const problems = [];
  p2.on("console", (m) => { if (m.type() === "error") problems.push(`console error: ${m.text()}`); });
  p2.on("pageerror", (e) => problems.push(`page error: ${e.message}`));
  const wait = (fn, arg) => p2.waitForFunction(fn, arg, { timeout: 30000, polling: 100 });
  try {
    const { race_id: id } = await api(guarded.base, "POST", "/races", {
      track: "hairpin",
      agents: [{ id: "ego", model: "dubins", v_max: 2.4, planner: "rapid" },
               { id: "opp", model: "dubins", v_max: 2.5, planner: "reactive" }],
    }, TOKEN);
    const states = { ego: [2.5, 0.35, 1.0, 0.0], opp: [1.3, -0.35, 1.0, 0.0] };
    await api(guarded.base, "POST", `/races/${id}/plan`, { stamp: 0, states, ego: "ego" }, TOKEN);
    await assert.rejects(api(guarded.base, "GET", "/races"), /401/);  // reads are protected

    await p2.goto(`${guarded.base}/#race=${id}`);
    await p2.waitForSelector("#error:not([hidden])");
    assert.match(await p2.textContent("#error-text"), /protects reads/);
    assert.ok(await p2.isVisible("#token-form"), "the token form is shown");
    assert.equal(await p2.textContent("#race-title"), "", "nothing of the race before the token");

    await p2.fill("#token", TOKEN);
    await p2.click("#token-form button[type=submit]");
    await wait((x) => document.querySelector("#race-title").textContent.includes(x), id);
    await wait(() => document.querySelectorAll("#track-view [data-agent]").length === 2);
    await wait(() => document.querySelector("#mode-line").dataset.live === "yes");  // the stream took ?token=
    // A plan served now reaches the page over the stream.
    await api(guarded.base, "POST", `/races/${id}/plan`, { stamp: 0.1, states, ego: "opp" }, TOKEN);
    await wait(() => Number(document.querySelector("#solve-plot").dataset.points) >= 2);
    await screenshot(p2, "11-reads-protected");
    assert.deepEqual(problems, [], `the page logged errors:\n${problems.join("\n")}`);
  } finally {
    await p2.close();
    await guarded.stop();
  }
  noProblems();
});

test("the page says so when the daemon is unreachable", async () => {
  await page.click("#btn-live");
  browser.allowNetworkErrors(true);
  await daemon.stop();
  await page.waitForSelector("#error:not([hidden])", { timeout: 15000 });
  assert.match(await page.textContent("#error-text"), /unreachable/i);
  assert.equal(await page.textContent("#conn"), "daemon unreachable");
  await screenshot(page, "10-daemon-unreachable");
  noProblems();
});
