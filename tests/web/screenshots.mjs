// Regenerates the dashboard's screenshots in docs/figures (dashboard-*.png):
// the real efeplan-server on an ephemeral port with a temporary database,
// Debian's Chromium at 1280 x 800, each view driven as a person would.
//
//   node tests/web/screenshots.mjs path/to/efeplan-server [out-dir]
//
// (scripts/dashboard-screenshots.sh builds the server and calls this.)

import { mkdirSync, mkdtempSync, rmSync } from 'node:fs';
import { tmpdir } from 'node:os';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import { launchBrowser, serverPath, startServer, stopServer, waitHealthy } from './harness.mjs';

const here = path.dirname(fileURLToPath(import.meta.url));
const out = path.resolve(process.argv[3] || path.join(here, '..', '..', 'docs', 'figures'));
const DEADLINE_MS = 15 * 60_000;

const watchdog = setTimeout(() => { console.error('screenshots: took longer than 15 minutes'); cleanup().then(() => process.exit(1)); }, DEADLINE_MS);
let server;
let context;
let dbDir;
let profileDir;

async function cleanup() {
  if (context) await context.close().catch(() => {});
  await stopServer(server);
  for (const d of [dbDir, profileDir]) if (d) rmSync(d, { recursive: true, force: true });
}

const waitPlot = (page, id, kind, n = 1, timeout = 180_000) => page.waitForFunction(([el, k, m]) => (document.getElementById(el).data || [])
  .filter((t) => t.meta && t.meta.kind === k).length >= m, [id, kind, n], { timeout });

async function main() {
  if (!serverPath) throw new Error('usage: node tests/web/screenshots.mjs path/to/efeplan-server [out-dir]');
  mkdirSync(out, { recursive: true });
  dbDir = mkdtempSync(path.join(tmpdir(), 'efeplan-shots-db-'));
  profileDir = mkdtempSync(path.join(tmpdir(), 'efeplan-shots-chromium-'));
  server = startServer(dbDir);
  const base = `http://127.0.0.1:${await server.ready}`;
  await waitHealthy(base);
  context = await launchBrowser(profileDir);
  const page = context.pages()[0] || await context.newPage();
  page.setDefaultTimeout(60_000);
  const errors = [];
  page.on('pageerror', (e) => errors.push(String(e)));
  const shot = async (name, fullPage = false) => {
    await page.waitForTimeout(400);
    await page.screenshot({ path: path.join(out, name), fullPage });
    console.log(`wrote ${path.join(out, name)}`);
  };

  await page.goto(`${base}/#plan`, { waitUntil: 'load' });
  await page.waitForFunction(() => document.body.dataset.ready === 'true');
  // Plan: the paper's first step with ET2, ET1 and UT overlaid.
  const approx = page.getByLabel('Approximation', { exact: true });
  let n = 0;
  for (const a of ['ET2', 'ET1', 'UT']) {
    await approx.selectOption(a);
    await page.click('#plan-submit');
    await waitPlot(page, 'plan-plot', 'plan-means', ++n);
  }
  await shot('dashboard-plan.png');

  // Plan with a keep-out disk beside the station: ET2 and ET1 plan around it.
  await page.click('#plan-clear');
  const disks = page.locator('#plan-form .field[data-path="/constraints/keep_out"]');
  await disks.getByRole('button', { name: 'Add a keep-out disk' }).click();
  await disks.locator('textarea').fill('0.4 0 0.25');
  await page.locator('#plan-form').getByLabel(/Maximum probability of being in a disk/).fill('0.2');
  n = 0;
  for (const a of ['ET2', 'ET1']) {
    await approx.selectOption(a);
    await page.click('#plan-submit');
    await waitPlot(page, 'plan-plot', 'plan-means', ++n);
  }
  await shot('dashboard-keep-out.png');

  // Landscape: Figure 2.
  await page.click('#tab-landscape');
  await page.click('#landscape-submit');
  await waitPlot(page, 'landscape-plot', 'minimizer', 4);
  await shot('dashboard-landscape.png');

  // Accuracy: the paper's sensor at the paper's start, and the error map.
  await page.click('#tab-accuracy');
  await page.click('#accuracy-submit');
  await page.waitForFunction(() => document.querySelectorAll('#accuracy-error-table tbody tr').length > 0, null, { timeout: 120_000 });
  await page.locator('#accuracy-map-form').getByLabel('points', { exact: true }).first().fill('31');
  await page.locator('#accuracy-map-form').getByLabel('points', { exact: true }).nth(1).fill('31');
  await page.click('#accuracy-map-submit');
  await waitPlot(page, 'accuracy-map', 'error-map', 1, 600_000);
  await shot('dashboard-accuracy.png', true);

  // Runs: the paper's experiment, small, and its run page with a repetition played.
  await page.click('#tab-runs');
  await page.getByLabel('Name', { exact: true }).fill('kouw2024, 4 repetitions');
  await page.getByLabel('Repetitions per agent').fill('4');
  await page.getByLabel('Steps per trajectory').fill('15');
  await page.click('#run-submit');
  const card = page.locator('.progress-card').first();
  await card.waitFor();
  const id = await card.getAttribute('data-run-id');
  await page.waitForFunction((rid) => {
    const c = document.querySelector(`.progress-card[data-run-id="${CSS.escape(rid)}"]`);
    return c && ['done', 'failed', 'cancelled'].includes(c.dataset.status);
  }, id, { timeout: 600_000, polling: 500 });
  await page.click('#runs-refresh');
  await page.waitForFunction(() => /done/.test((document.querySelector('#runs-table tbody tr') || {}).innerText || ''));
  await card.getByRole('link', { name: 'Open' }).click();
  await waitPlot(page, 'run-plot', 'mean-true', 3);
  await shot('dashboard-run.png');
  await page.selectOption('#run-play-agent', 'EFE2');
  await page.click('#run-play-load');
  await page.locator('#run-playback').waitFor({ state: 'visible' });
  await page.locator('#run-play-step').fill('6');
  await waitPlot(page, 'run-playback-plot', 'playback-planned');
  await page.locator('#run-playback').scrollIntoViewIfNeeded();
  await page.locator('.playback').screenshot({ path: path.join(out, 'dashboard-playback.png') });
  console.log(`wrote ${path.join(out, 'dashboard-playback.png')}`);

  // A sweep of that run's set-up: horizon x measurement noise.
  await page.click('#run-sweep');
  await page.waitForFunction(() => document.getElementById('sweep-base').value === 'given' && document.querySelectorAll('#sweep-paths option').length > 10);
  await page.getByLabel('Sweep name').fill('horizon and range noise');
  await page.getByLabel('Field of axis 1').selectOption('/scenario/horizon');
  await page.getByLabel('Values of axis 1 (comma-separated)').fill('2, 5, 8');
  await page.click('#sweep-add-axis');
  await page.getByLabel('Field of axis 2').selectOption('/scenario/model/sensor/R/0/0');
  await page.getByLabel('Values of axis 2 given as').selectOption('linspace');
  await page.getByLabel('From (axis 2)').fill('1e-6');
  await page.getByLabel('To (axis 2)').fill('0.01');
  await page.getByLabel('Points (axis 2)').fill('3');
  await page.click('#sweep-submit');
  await page.waitForFunction(() => /^#sweeps\/./.test(window.location.hash));
  await page.waitForFunction(() => document.querySelectorAll('#sweep-table tbody tr').length === 9
    && [...document.querySelectorAll('#sweep-table tbody tr')].every((tr) => /done/.test(tr.innerText)), null, { timeout: 600_000, polling: 1000 });
  await waitPlot(page, 'sweep-plot', 'sweep-heatmap', 3);
  await shot('dashboard-sweep.png', true);
  await page.selectOption('#sweep-metric', 'min_station_distance_mean');
  await page.selectOption('#sweep-figure', 'lines:0');
  await waitPlot(page, 'sweep-plot', 'sweep-line', 9);
  await page.locator('#sweep-plot').screenshot({ path: path.join(out, 'dashboard-sweep-lines.png') });
  console.log(`wrote ${path.join(out, 'dashboard-sweep-lines.png')}`);

  // The same experiment with a keep-out disk at the station, compared with the first run.
  await page.click('#tab-runs');
  await page.waitForFunction(() => !document.getElementById('runs-list-view').hidden);
  await page.locator('#run-form .field[data-path="/preset#choice"] select').selectOption('kouw2024');
  await page.getByLabel('Name', { exact: true }).fill('kouw2024 with a keep-out disk');
  const runDisks = page.locator('#run-form .field[data-path="/scenario/constraints/keep_out"]');
  await runDisks.getByRole('button', { name: 'Add a keep-out disk' }).click();
  await page.locator('#run-form').getByLabel(/Maximum probability of being in a disk/).fill('0.2');
  await page.click('#run-submit');
  const card2 = page.locator('.progress-card').first();
  await page.waitForFunction((rid) => {
    const c = document.querySelector('.progress-card');
    return c && c.dataset.runId !== rid && ['done', 'failed', 'cancelled'].includes(c.dataset.status);
  }, id, { timeout: 600_000, polling: 500 });
  const id2 = await card2.getAttribute('data-run-id');
  await page.click('#runs-refresh');
  await page.waitForFunction((rid) => document.querySelector(`#runs-table tbody tr[data-run-id="${CSS.escape(rid)}"] .collision`), id2);
  await page.check(`#runs-table tbody tr[data-run-id="${id2}"] input.compare-pick`);
  await shot('dashboard-runs.png');
  // The first run is a page older (the sweep's runs came in between); ticks stay across pages.
  await page.click('#runs-next');
  await page.check(`#runs-table tbody tr[data-run-id="${id}"] input.compare-pick`);
  await page.click('#runs-compare');
  await waitPlot(page, 'compare-plot', 'compare-mean', 6);
  await shot('dashboard-compare.png', true);
  if (errors.length) throw new Error(`page errors: ${errors.join('; ')}`);
}

main().then(async () => { clearTimeout(watchdog); await cleanup(); }, async (err) => {
  clearTimeout(watchdog);
  console.error(err);
  await cleanup();
  process.exit(1);
});
