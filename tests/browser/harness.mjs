// What the browser tests stand on: the real daemon on a free loopback port with a fresh state
// dir, Debian's chromium through playwright-core with a fresh profile, and a record of every
// console error and page error.
import { spawn } from "node:child_process";
import fs from "node:fs";
import net from "node:net";
import os from "node:os";
import path from "node:path";
import { fileURLToPath } from "node:url";
import { chromium } from "playwright-core";

export const HERE = path.dirname(fileURLToPath(import.meta.url));
export const REPO = path.resolve(HERE, "..", "..");
export const ARTIFACTS = path.join(HERE, "artifacts");

export function rapidBinary() {
  if (process.env.RAPID_BIN) {
    if (!fs.existsSync(process.env.RAPID_BIN)) throw new Error(`RAPID_BIN=${process.env.RAPID_BIN} does not exist`);
    return process.env.RAPID_BIN;
  }
  const candidates = [
    path.join(REPO, "build-lead/apps/rapid/rapid"),
    path.join(REPO, "build/release/apps/rapid/rapid"),
  ].filter(Boolean);
  for (const c of candidates) {
    if (fs.existsSync(c)) return c;
  }
  throw new Error(`no rapid binary: tried ${candidates.join(", ")} (set RAPID_BIN)`);
}

function freePort() {
  return new Promise((resolve, reject) => {
    const s = net.createServer();
    s.unref();
    s.on("error", reject);
    s.listen(0, "127.0.0.1", () => {
      const { port } = s.address();
      s.close(() => resolve(port));
    });
  });
}

export async function startDaemon(extraArgs = []) {
  const bin = rapidBinary();
  const port = await freePort();
  const stateDir = fs.mkdtempSync(path.join(os.tmpdir(), "rapid-browser-state-"));
  const logPath = path.join(ARTIFACTS, "daemon.log");
  fs.mkdirSync(ARTIFACTS, { recursive: true });
  const log = fs.openSync(logPath, "w");
  const child = spawn(bin, ["serve", "--listen", `127.0.0.1:${port}`, "--state-dir", stateDir,
                            "--web-root", path.join(REPO, "web_static"), "--log-level", "warn",
                            ...extraArgs],
                      { stdio: ["ignore", log, log] });
  const base = `http://127.0.0.1:${port}`;
  const deadline = Date.now() + 20000;
  for (;;) {
    if (child.exitCode !== null) {
      throw new Error(`rapid serve exited with ${child.exitCode}: see ${logPath}`);
    }
    try {
      const r = await fetch(`${base}/healthz`);
      if (r.ok) break;
    } catch { /* not listening yet */ }
    if (Date.now() > deadline) throw new Error(`rapid serve did not answer on ${base} in 20 s`);
    await new Promise((r) => setTimeout(r, 100));
  }
  return {
    base, port, stateDir, child, bin,
    async stop() {
      if (child.exitCode !== null) return;
      const exited = new Promise((r) => child.once("exit", r));
      child.kill("SIGTERM");
      const timer = setTimeout(() => child.kill("SIGKILL"), 5000);
      await exited;
      clearTimeout(timer);
      fs.rmSync(stateDir, { recursive: true, force: true });
    },
  };
}

export async function startBrowser() {
  const profile = fs.mkdtempSync(path.join(os.tmpdir(), "rapid-browser-profile-"));
  const context = await chromium.launchPersistentContext(profile, {
    executablePath: process.env.CHROMIUM || "/usr/bin/chromium",
    headless: true,
    args: ["--no-sandbox", "--disable-background-networking"],
    viewport: { width: 1440, height: 900 },
    acceptDownloads: true,
  });
  const page = context.pages()[0] || (await context.newPage());
  const problems = [];
  // Network errors are expected only while a test has the daemon down on purpose.
  let allowNetworkErrors = false;
  page.on("console", (m) => {
    if (m.type() !== "error") return;
    const text = m.text();
    if (allowNetworkErrors && /ERR_CONNECTION_REFUSED|WebSocket connection to .* failed|ERR_CONNECTION_RESET|ERR_EMPTY_RESPONSE/.test(text)) return;
    problems.push(`console error: ${text} (${m.location().url}:${m.location().lineNumber})`);
  });
  page.on("pageerror", (e) => problems.push(`page error: ${e.message}\n${e.stack || ""}`));
  return {
    context, page, problems, profile,
    allowNetworkErrors(v) { allowNetworkErrors = v; },
    async close() {
      await context.close();
      fs.rmSync(profile, { recursive: true, force: true });
    },
  };
}

export async function api(base, method, route, body, token = "") {
  const headers = body === undefined ? {} : { "Content-Type": "application/json" };
  if (token) headers.Authorization = `Bearer ${token}`;
  const r = await fetch(`${base}/api/v1${route}`, {
    method,
    headers,
    body: body === undefined ? undefined : JSON.stringify(body),
  });
  const text = await r.text();
  if (!r.ok) throw new Error(`${method} ${route}: ${r.status} ${text}`);
  return route.endsWith("/log") || route.includes("/log?")
    ? text.split("\n").filter(Boolean).map((l) => JSON.parse(l))
    : JSON.parse(text);
}

export async function screenshot(page, name) {
  fs.mkdirSync(ARTIFACTS, { recursive: true });
  const file = path.join(ARTIFACTS, `${name}.png`);
  await page.screenshot({ path: file });
  return file;
}
