// What the dashboard's browser test and its screenshot script share: the
// real efeplan-server on an ephemeral loopback port with a temporary
// database, Debian's Chromium through playwright-core, and JSON requests to
// the API. Every process started here is stopped by the caller's cleanup.

import assert from 'node:assert/strict';
import { spawn } from 'node:child_process';
import { existsSync } from 'node:fs';
import path from 'node:path';
import { fileURLToPath } from 'node:url';

const here = path.dirname(fileURLToPath(import.meta.url));
export const serverPath = process.argv[2] || process.env.EFEPLAN_SERVER || '';
export const webRoot = path.resolve(process.env.EFEPLAN_WEB_ROOT || path.join(here, '..', '..', 'web'));
export const chromiumPath = process.env.CHROMIUM || '/usr/bin/chromium';

export const STARTUP_MS = 30_000;
const HEALTH_MS = 15_000;

// The server prints its address once it listens; be tolerant about the words.
export function findPort(text) {
  const url = /https?:\/\/(?:127\.0\.0\.1|localhost|\[::1\]|0\.0\.0\.0):(\d{2,5})/.exec(text);
  if (url) return Number(url[1]);
  const word = /\bport\b[^0-9\n]{0,4}(\d{2,5})\b/i.exec(text);
  return word ? Number(word[1]) : null;
}

export function startServer(dbDir, extraArgs = []) {
  assert.ok(existsSync(serverPath), `no efeplan-server at ${serverPath}`);
  const env = { ...process.env, EFEPLAN_HOST: '127.0.0.1' };
  delete env.EFEPLAN_API_KEY;
  delete env.EFEPLAN_PORT;
  delete env.EFEPLAN_DB;
  const proc = spawn(serverPath, ['--port', '0', '--db', path.join(dbDir, 'efeplan.db'), '--web-root', webRoot, ...extraArgs], {
    env, stdio: ['ignore', 'pipe', 'pipe'],
  });
  let output = '';
  const ready = new Promise((resolve, reject) => {
    const timer = setTimeout(() => reject(new Error(`efeplan-server printed no port within ${STARTUP_MS} ms:\n${output}`)), STARTUP_MS);
    const onData = (chunk) => {
      output += chunk.toString();
      const port = findPort(output);
      if (port) { clearTimeout(timer); resolve(port); }
    };
    proc.stdout.on('data', onData);
    proc.stderr.on('data', onData);
    proc.on('error', (e) => { clearTimeout(timer); reject(e); });
    proc.on('exit', (code, signal) => { clearTimeout(timer); reject(new Error(`efeplan-server exited (${code ?? signal}) before listening:\n${output}`)); });
  });
  return { proc, ready, log: () => output };
}

export async function waitHealthy(base) {
  const deadline = Date.now() + HEALTH_MS;
  let last = '';
  while (Date.now() < deadline) {
    try {
      const res = await fetch(`${base}/healthz`, { signal: AbortSignal.timeout(1000) });
      if (res.ok) return;
      last = `status ${res.status}`;
    } catch (e) {
      last = e.message;
    }
    await new Promise((r) => setTimeout(r, 100));
  }
  throw new Error(`${base}/healthz did not answer ok within ${HEALTH_MS} ms (${last})`);
}

export async function apiJson(base, method, url, body) {
  const res = await fetch(`${base}/${url}`, {
    method,
    headers: body === undefined ? {} : { 'Content-Type': 'application/json' },
    body: body === undefined ? undefined : JSON.stringify(body),
    signal: AbortSignal.timeout(120_000),
  });
  const text = await res.text();
  return { status: res.status, body: text ? JSON.parse(text) : null };
}

export async function launchBrowser(profileDir) {
  let chromium;
  try {
    ({ chromium } = await import('playwright-core'));
  } catch (e) {
    throw new Error(`playwright-core is not installed in tests/web (run scripts/bootstrap.sh --test, or npm ci in tests/web): ${e.message}`);
  }
  assert.ok(existsSync(chromiumPath), `no Chromium at ${chromiumPath} (scripts/bootstrap.sh --test installs Debian's chromium)`);
  return chromium.launchPersistentContext(profileDir, {
    executablePath: chromiumPath,
    headless: true,
    args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-background-networking',
      '--disable-component-update', '--no-first-run', '--disable-sync'],
    viewport: { width: 1280, height: 800 },
    acceptDownloads: true,
    timeout: STARTUP_MS,
  });
}

export async function stopServer(server) {
  if (!server || server.proc.exitCode !== null) return;
  server.proc.kill('SIGTERM');
  await Promise.race([new Promise((r) => server.proc.once('exit', r)), new Promise((r) => setTimeout(r, 5000))]);
  if (server.proc.exitCode === null) server.proc.kill('SIGKILL');
}

