// Does the Node.js running this script satisfy the `engines.node` range that the lock file records
// for playwright-core? Prints a clear message and exits 1 when it does not (run.sh calls it before
// `npm ci`: a Playwright that refuses this Node fails later with a less helpful error).
// Handles the range forms npm packages use: ">=18", ">=16.0.0 <20", "^18.12 || >=20", "18.x", "~20.1".
import { readFileSync } from 'node:fs';
import { fileURLToPath } from 'node:url';

function parse(version) {
  const parts = version.replace(/^[v=]/, '').split('.');
  return [0, 1, 2].map((i) => (parts[i] === undefined || /^[x*]$/i.test(parts[i]) ? null : Number(parts[i])));
}

function compare(a, b) {
  for (let i = 0; i < 3; i += 1) if (a[i] !== b[i]) return a[i] < b[i] ? -1 : 1;
  return 0;
}

// One comparator ("<op><version>") against the full version `have` ([major, minor, patch]).
function satisfies(have, comparator) {
  const m = /^(>=|<=|>|<|=|\^|~)?\s*(.+)$/.exec(comparator);
  if (!m) throw new Error(`cannot read the range part '${comparator}'`);
  const op = m[1] || '=';
  const want = parse(m[2]);
  if (want.some((p) => p !== null && Number.isNaN(p))) throw new Error(`cannot read the version '${m[2]}'`);
  const low = want.map((p) => p ?? 0);
  const fixed = want.findIndex((p) => p === null); // "18.x": the parts before the x are fixed
  const cmp = compare(have, low);
  if (op === '>=') return cmp >= 0;
  if (op === '>') return cmp > 0;
  if (op === '<=') return cmp <= 0;
  if (op === '<') return cmp < 0;
  const prefix = (n) => have.slice(0, n).every((p, i) => p === low[i]);
  if (op === '^') {
    const first = low.findIndex((p) => p !== 0); // ^0.2.3 fixes 0.2, ^1.2 fixes 1
    return cmp >= 0 && prefix(first === -1 ? 3 : first + 1);
  }
  if (op === '~') return cmp >= 0 && prefix(want[1] === null ? 1 : 2);
  return prefix(fixed === -1 ? 3 : fixed);
}

export function inRange(version, range) {
  const have = parse(version);
  return range
    .split('||')
    .map((alt) => alt.trim().replace(/(>=|<=|>|<|=|\^|~)\s+/g, '$1'))
    .some((alt) => alt === '' || alt === '*' || alt.split(/\s+/).every((c) => satisfies(have, c)));
}

// node check_node.mjs [LOCKFILE]: the lock file beside this script by default.
function main(lockPath) {
const lock = JSON.parse(readFileSync(lockPath, 'utf8'));
const entry = lock.packages?.['node_modules/playwright-core'];
if (!entry) {
  console.error('check_node: package-lock.json has no node_modules/playwright-core entry');
  process.exit(1);
}
const range = entry.engines?.node;
if (!range) return;
let ok;
try {
  ok = inRange(process.versions.node, range);
} catch (e) {
  console.error(`check_node: playwright-core ${entry.version} asks for Node.js "${range}": ${e.message}`);
  process.exit(1);
}
if (!ok) {
  console.error(
    `check_node: the lock file pins playwright-core ${entry.version}, which needs Node.js ${range}, ` +
      `but this is Node.js ${process.version} (${process.execPath}). Either run with a Node.js that ` +
      `matches, or pin a playwright-core whose engines accept this one (Debian 12's Node.js 18 works ` +
      `with playwright-core 1.60): npm install --save-exact playwright-core@VERSION in tests/browser.`,
  );
  process.exit(1);
}
}

if (process.argv[1] === fileURLToPath(import.meta.url)) {
  main(process.argv[2] ?? fileURLToPath(new URL('./package-lock.json', import.meta.url)));
}
