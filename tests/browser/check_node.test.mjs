// The Node.js version check of run.sh (check_node.mjs): the range forms npm packages use, and the
// message when the locked playwright-core does not accept the Node.js that runs the tests.
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { spawnSync } from 'node:child_process';
import { mkdtempSync, writeFileSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join } from 'node:path';
import { fileURLToPath } from 'node:url';
import { inRange } from './check_node.mjs';

test('engines ranges', () => {
  const cases = [
    ['18.20.4', '>=18', true],
    ['18.20.4', '>=20', false],
    ['20.0.0', '>=20', true],
    ['18.20.4', '>=18.12.0 <20', true],
    ['20.1.0', '>=18.12.0 <20', false],
    ['18.20.4', '^18.12 || >=20', true],
    ['19.0.0', '^18.12 || >=20', false],
    ['18.11.0', '^18.12', false],
    ['18.20.4', '18.x', true],
    ['19.1.0', '18.x', false],
    ['20.1.5', '~20.1', true],
    ['20.2.0', '~20.1', false],
    ['18.20.4', '>= 18', true],
    ['18.20.4', '*', true],
  ];
  for (const [version, range, want] of cases) assert.equal(inRange(version, range), want, `${version} in "${range}"`);
});

function runCheck(engines) {
  const dir = mkdtempSync(join(tmpdir(), 'check-node-'));
  const lock = join(dir, 'package-lock.json');
  writeFileSync(lock, JSON.stringify({ packages: { 'node_modules/playwright-core': { version: '9.9.9', engines: { node: engines } } } }));
  const script = fileURLToPath(new URL('./check_node.mjs', import.meta.url));
  return spawnSync(process.execPath, [script, lock], { encoding: 'utf8' });
}

test('a lock whose playwright-core refuses this Node.js fails with a message naming both', () => {
  const r = runCheck('>=999');
  assert.equal(r.status, 1);
  assert.match(r.stderr, /playwright-core 9\.9\.9, which needs Node\.js >=999/);
  assert.match(r.stderr, new RegExp(`this is Node\\.js ${process.version.replace(/\./g, '\\.')}`));
});

test('a lock whose playwright-core accepts this Node.js passes', () => {
  const r = runCheck(`>=${process.versions.node.split('.')[0]}`);
  assert.equal(r.status, 0, r.stderr);
});
