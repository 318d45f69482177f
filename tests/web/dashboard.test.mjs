// Browser test of the efeplan dashboard (web/): Debian's Chromium, driven by
// playwright-core, against the real efeplan-server on an ephemeral loopback
// port with a temporary database.
//
//   node tests/web/dashboard.test.mjs path/to/efeplan-server
//   (or EFEPLAN_SERVER=path/to/efeplan-server node tests/web/dashboard.test.mjs)
//
// Environment: CHROMIUM (default /usr/bin/chromium), EFEPLAN_WEB_ROOT
// (default ../../web from this file). Screenshots go to tests/web/artifacts/.

import assert from 'node:assert/strict';
import { existsSync, mkdirSync, mkdtempSync, readFileSync, rmSync } from 'node:fs';
import { tmpdir } from 'node:os';
import path from 'node:path';
import { after, before, describe, test } from 'node:test';
import { fileURLToPath, pathToFileURL } from 'node:url';

import {
  apiJson, launchBrowser, serverPath, startServer, stopServer, waitHealthy, webRoot,
} from './harness.mjs';

const here = path.dirname(fileURLToPath(import.meta.url));
const artifacts = path.join(here, 'artifacts');
const ACTION_MS = 30_000;

const AGENT_COLORS = { EFE1: '#E69F00', EFE2: '#0072B2', EFER: '#009E73', EFEU: '#CC79A7', MPC: '#D55E00' };
const METRICS = ['final_distance_mean', 'min_station_distance_mean', 'estimation_error_mean', 'lost_fraction', 'plan_ms_median'];

function close(actual, expected, what) {
  assert.equal(typeof actual, 'number', `${what}: plotted value is not a number (${actual})`);
  assert.equal(typeof expected, 'number', `${what}: API value is not a number (${expected})`);
  const tol = 1e-9 * (1 + Math.abs(expected));
  assert.ok(Math.abs(actual - expected) <= tol, `${what}: plotted ${actual}, API ${expected}`);
}

function closeArrays(actual, expected, what) {
  assert.equal(actual.length, expected.length, `${what}: ${actual.length} plotted values, ${expected.length} from the API`);
  expected.forEach((e, i) => close(actual[i], e, `${what}[${i}]`));
}

// Per-agent summary objects, whether the server keys them by agent or lists them.
function summaryByAgent(summary) {
  const out = {};
  if (Array.isArray(summary)) for (const s of summary) out[s.name || s.agent] = s;
  else if (summary && Array.isArray(summary.agents)) for (const s of summary.agents) out[s.name || s.agent] = s;
  else if (summary) for (const [k, v] of Object.entries(summary)) if (v && typeof v === 'object' && !Array.isArray(v)) out[k] = v;
  return out;
}

// No server named: nothing to test against (skipped). A named server that is
// not there is a failure, so a broken build never passes as a skip.
const skipReason = serverPath === '' ? 'no efeplan-server binary given (first argument or EFEPLAN_SERVER)' : false;

describe('efeplan dashboard in Chromium', { skip: skipReason }, () => {
  let server;
  let base;
  let context;
  let page;
  let dbDir;
  let profileDir;
  let phase = 'load';
  const consoleErrors = [];
  const pageErrors = [];
  const failedRequests = [];
  const badResponses = [];

  const problems = (p) => ({
    console: consoleErrors.filter((e) => e.phase === p),
    failed: failedRequests.filter((e) => e.phase === p),
    bad: badResponses.filter((e) => e.phase === p),
  });
  const assertClean = (p) => {
    const { console: c, failed, bad } = problems(p);
    assert.deepEqual(c, [], `console errors during ${p}`);
    assert.deepEqual(failed, [], `failed requests during ${p}`);
    assert.deepEqual(bad, [], `error responses during ${p}`);
    assert.deepEqual(pageErrors, [], 'uncaught page errors');
  };
  const plotData = (id) => page.evaluate((elId) => {
    const gd = document.getElementById(elId);
    return gd && gd.data ? JSON.parse(JSON.stringify(gd.data)) : [];
  }, id);
  const shot = async (name) => {
    await page.waitForTimeout(300);  // let Plotly finish its transitions
    await page.screenshot({ path: path.join(artifacts, name), fullPage: true });
  };

  let meanAndSe;

  before(async () => {
    assert.ok(existsSync(path.join(webRoot, 'index.html')), `no dashboard at ${webRoot}`);
    // The dashboard's own statistics helper, to check it against the server's summary.
    ({ meanAndSe } = await import(pathToFileURL(path.join(webRoot, 'js', 'geometry.js')).href));
    assert.ok(existsSync(path.join(webRoot, 'node_modules', 'plotly.js-cartesian-dist-min')), `web/node_modules is missing (npm ci in ${webRoot})`);
    mkdirSync(artifacts, { recursive: true });
    dbDir = mkdtempSync(path.join(tmpdir(), 'efeplan-web-db-'));
    profileDir = mkdtempSync(path.join(tmpdir(), 'efeplan-web-chromium-'));
    server = startServer(dbDir);
    const port = await server.ready;
    base = `http://127.0.0.1:${port}`;
    await waitHealthy(base);
    context = await launchBrowser(profileDir);
    page = context.pages()[0] || await context.newPage();
    page.setDefaultTimeout(ACTION_MS);
    page.on('console', (msg) => { if (msg.type() === 'error') consoleErrors.push({ phase, text: msg.text(), url: msg.location().url }); });
    page.on('pageerror', (err) => pageErrors.push(String(err)));
    page.on('requestfailed', (req) => failedRequests.push({ phase, url: req.url(), failure: req.failure() && req.failure().errorText }));
    page.on('response', (res) => { if (res.status() >= 400) badResponses.push({ phase, url: res.url(), status: res.status() }); });
  });

  after(async () => {
    if (context) await context.close().catch(() => {});
    await stopServer(server);
    for (const d of [dbDir, profileDir]) if (d) rmSync(d, { recursive: true, force: true });
  });

  test('the page loads with no console errors and no failed requests, and is keyboard-usable', { timeout: 60_000 }, async () => {
    phase = 'load';
    await page.goto(`${base}/`, { waitUntil: 'load' });
    await page.waitForFunction(() => window.Plotly && document.querySelector('#plan-plot.js-plotly-plot') && document.body.dataset.ready === 'true');
    // No mode bar button uploads anything (Plotly's cloud / Chart Studio
    // "share"), and every graph offers SVG and CSV exports.
    const modebar = await page.evaluate(() => {
      const gd = document.getElementById('plan-plot');
      return {
        cloud: gd._context.showSendToCloud,
        titles: [...gd.querySelectorAll('.modebar-btn')].map((b) => b.getAttribute('data-title')),
      };
    });
    assert.equal(modebar.cloud, false);
    assert.ok(!modebar.titles.some((t) => /cloud|chart studio|share|edit in/i.test(t || '')), JSON.stringify(modebar.titles));
    assert.ok(modebar.titles.includes('Download as SVG') && modebar.titles.includes('Download the data as CSV'), JSON.stringify(modebar.titles));
    assert.equal(await page.getAttribute('#tab-plan', 'aria-selected'), 'true');
    // Arrow keys move between the tabs.
    const selected = (tab) => page.waitForFunction((id) => document.getElementById(id).getAttribute('aria-selected') === 'true'
      && document.activeElement && document.activeElement.id === id, tab);
    await page.focus('#tab-plan');
    await page.keyboard.press('ArrowRight');
    await selected('tab-landscape');
    assert.equal(await page.isVisible('#panel-landscape'), true);
    assert.equal(await page.isVisible('#panel-plan'), false);
    await page.keyboard.press('End');
    await selected('tab-agents');
    await page.keyboard.press('Home');
    await selected('tab-plan');
    await page.keyboard.press('ArrowLeft');
    await selected('tab-agents');
    await page.keyboard.press('ArrowRight');
    await selected('tab-plan');
    // Every visible input has a label.
    const unlabelled = await page.evaluate(() => [...document.querySelectorAll('input, select, textarea')]
      .filter((el) => el.offsetParent !== null && el.labels.length === 0 && !el.getAttribute('aria-label'))
      .map((el) => el.id || el.name || el.outerHTML.slice(0, 60)));
    assert.deepEqual(unlabelled, []);
    await page.waitForLoadState('networkidle');
    assertClean('load');
  });

  test('a plan is drawn with the numbers the API returns, and plans overlay', { timeout: 180_000 }, async () => {
    phase = 'plan';
    await page.click('#tab-plan');
    await page.click('#plan-submit');
    await page.waitForFunction(() => (document.getElementById('plan-plot').data || []).some((t) => t.meta && t.meta.kind === 'plan-means'));
    const request = JSON.parse(await page.inputValue('#plan-raw'));
    assert.deepEqual(request.belief.mean, [0, -1, 0, 0], 'the form starts from the paper\'s x0');
    assert.equal(request.horizon, 5);
    const direct = await apiJson(base, 'POST', 'v1/plan', request);
    assert.equal(direct.status, 200, JSON.stringify(direct.body));
    const plan = direct.body;
    const data = await plotData('plan-plot');
    const means = data.filter((t) => t.meta && t.meta.kind === 'plan-means');
    assert.equal(means.length, 1);
    closeArrays(means[0].x, plan.steps.map((s) => s.state.mean[0]), 'planned x1');
    closeArrays(means[0].y, plan.steps.map((s) => s.state.mean[1]), 'planned x2');
    assert.equal(means[0].line.color, AGENT_COLORS.EFE2, 'ET2 with ambiguity is drawn in EFE2\'s colour');
    // Each 1-sigma ellipse is centred on its planned mean.
    const ell = data.find((t) => t.meta && t.meta.kind === 'plan-ellipses');
    const segments = [];
    let cur = [];
    ell.x.forEach((x, i) => { if (x === null) { segments.push(cur); cur = []; } else cur.push([x, ell.y[i]]); });
    assert.equal(segments.length, plan.steps.length);
    segments.forEach((seg, k) => {
      const pts = seg.slice(0, -1);
      const cx = pts.reduce((a, p) => a + p[0], 0) / pts.length;
      const cy = pts.reduce((a, p) => a + p[1], 0) / pts.length;
      assert.ok(Math.abs(cx - plan.steps[k].state.mean[0]) < 1e-9 && Math.abs(cy - plan.steps[k].state.mean[1]) < 1e-9, `ellipse ${k} centre`);
      // The ellipse's semi-axes satisfy (p - m)^T P^-1 (p - m) = 1 for the position block P.
      const P = plan.steps[k].state.cov;
      const det = P[0][0] * P[1][1] - P[0][1] * P[1][0];
      const [dx, dy] = [pts[5][0] - cx, pts[5][1] - cy];
      const q = (P[1][1] * dx * dx - 2 * P[0][1] * dx * dy + P[0][0] * dy * dy) / det;
      assert.ok(Math.abs(q - 1) < 1e-6, `ellipse ${k} is the 1-sigma contour (${q})`);
    });
    // The per-step bars and the controls are the API's numbers.
    // The control bars leave out the constant (D_u / 2) log(2 pi / eta) of
    // -log N(u | 0, eta^-1 I), which is stated under them: what is left is
    // (eta / 2) |u|^2 of the planned controls.
    const eta = request.objective.control_precision;
    const constant = 0.5 * 2 * (Math.log(2 * Math.PI) - Math.log(eta));
    const bars = await plotData('plan-bars');
    for (const key of ['risk', 'ambiguity']) {
      const t = bars.find((b) => b.meta && b.meta.kind === `term-${key}`);
      closeArrays(t.y, plan.steps.map((s) => s[key]), `${key} bars`);
    }
    const ctlBars = bars.find((b) => b.meta && b.meta.kind === 'term-control');
    closeArrays(ctlBars.y, plan.steps.map((s) => s.control - constant), 'control bars');
    plan.controls.forEach((u, k) => {
      const quad = 0.5 * eta * u.reduce((a, v) => a + v * v, 0);
      assert.ok(Math.abs(ctlBars.y[k] - quad) < 1e-6 * (1 + constant), `control bar ${k}: ${ctlBars.y[k]} vs (eta/2)|u|^2 = ${quad}`);
    });
    assert.match(await page.innerText('#plan-control-constant'), new RegExp(constant.toPrecision(5).replace('.', '\\.')));
    const ctl = await plotData('plan-controls');
    for (const c of [0, 1]) {
      const t = ctl.find((b) => b.meta && b.meta.kind === 'plan-control' && b.meta.component === c);
      closeArrays(t.y, plan.controls.map((u) => u[c]), `u${c + 1}`);
    }
    const row = page.locator('#plan-table tbody tr').first();
    assert.match(await row.innerText(), new RegExp(String(plan.solver.status)));

    // Switch approximation and ambiguity: each new plan is overlaid in its agent's colour.
    const switches = [
      { approx: 'ET1', ambiguity: true, agent: 'EFE1' },
      { approx: 'UT', ambiguity: true, agent: 'EFEU' },
      { approx: 'ET2', ambiguity: false, agent: 'EFER' },
    ];
    for (const [i, s] of switches.entries()) {
      await page.getByLabel('Approximation', { exact: true }).selectOption(s.approx);
      await page.getByLabel('Include the ambiguity term').setChecked(s.ambiguity);
      await page.click('#plan-submit');
      await page.waitForFunction((n) => (document.getElementById('plan-plot').data || []).filter((t) => t.meta && t.meta.kind === 'plan-means').length === n, i + 2);
      const req = JSON.parse(await page.inputValue('#plan-raw'));
      assert.equal(req.objective.approximation, s.approx);
      assert.equal(req.objective.ambiguity, s.ambiguity);
      const d2 = await apiJson(base, 'POST', 'v1/plan', req);
      assert.equal(d2.status, 200, JSON.stringify(d2.body));
      const latest = (await plotData('plan-plot')).filter((t) => t.meta && t.meta.kind === 'plan-means').pop();
      closeArrays(latest.x, d2.body.steps.map((st) => st.state.mean[0]), `${s.agent} planned x1`);
      closeArrays(latest.y, d2.body.steps.map((st) => st.state.mean[1]), `${s.agent} planned x2`);
      assert.equal(latest.meta.agent, s.agent);
      assert.equal(latest.line.color, AGENT_COLORS[s.agent]);
    }
    assert.equal(await page.locator('#plan-table tbody tr').count(), 4);
    await shot('plan.png');
    // Clear removes every overlay.
    await page.click('#plan-clear');
    await page.waitForFunction(() => !(document.getElementById('plan-plot').data || []).some((t) => t.meta && t.meta.kind === 'plan-means'));
    assert.equal(await page.locator('#plan-table tbody tr').count(), 0);
    // Back to one plan of the paper's set-up for the validation test.
    await page.getByLabel('Include the ambiguity term').setChecked(true);
    assertClean('plan');
  });

  test('the landscape marks the minimisers the API returns on a shared colour scale', { timeout: 240_000 }, async () => {
    phase = 'landscape';
    await page.click('#tab-landscape');
    // The form shows the paper's four objectives, bearings unwrapped.
    const checked = await page.$$eval('.field[data-path="/objectives"] input[type="checkbox"]', (boxes) => boxes.filter((b) => b.checked).map((b) => b.value));
    assert.deepEqual(checked.sort(), ['EFE1', 'EFE2', 'EFER', 'EFEU']);
    // Angles are wrapped as the API does by default.
    assert.equal(await page.locator('#landscape-form').getByLabel('Wrap angle differences into (-pi, pi]').isChecked(), true);
    await page.click('#landscape-submit');
    await page.waitForFunction(() => (document.getElementById('landscape-plot').data || []).filter((t) => t.meta && t.meta.kind === 'minimizer').length === 4, null, { timeout: 180_000 });
    const request = JSON.parse(await page.inputValue('#landscape-raw'));
    assert.deepEqual(request.x, { min: -1.5, max: 1.5, n: 100 });
    assert.deepEqual(request.y, { min: -0.8, max: 2.2, n: 100 });
    const direct = await apiJson(base, 'POST', 'v1/landscape', request);
    assert.equal(direct.status, 200, JSON.stringify(direct.body));
    const data = await plotData('landscape-plot');
    const markers = data.filter((t) => t.meta && t.meta.kind === 'minimizer');
    assert.deepEqual(markers.map((m) => m.meta.objective).sort(), ['EFE1', 'EFE2', 'EFER', 'EFEU']);
    for (const m of markers) {
      const expected = direct.body.minimizers[m.meta.objective];
      close(m.x[0], expected.x, `${m.meta.objective} minimiser x1`);
      close(m.y[0], expected.y, `${m.meta.objective} minimiser x2`);
    }
    // One colour axis for all panels, with the range the caption states.
    const maps = data.filter((t) => t.meta && t.meta.kind === 'landscape');
    assert.equal(maps.length, 4);
    assert.ok(maps.every((t) => t.coloraxis === 'coloraxis'));
    const layout = await page.evaluate(() => JSON.parse(JSON.stringify(document.getElementById('landscape-plot').layout.coloraxis)));
    let min = Infinity;
    for (const name of Object.keys(direct.body.values)) for (const col of direct.body.values[name]) for (const v of col) if (typeof v === 'number' && v < min) min = v;
    close(layout.cmin, min, 'colour scale minimum');
    const caption = await page.innerText('#landscape-caption');
    assert.match(caption, /Shared colour scale/);
    assert.equal(await page.locator('#landscape-table tbody tr').count(), 4);
    await shot('landscape.png');
    await page.selectOption('#landscape-style', 'contour');
    await page.waitForFunction(() => (document.getElementById('landscape-plot').data || []).some((t) => t.type === 'contour'));
    await shot('landscape-contour.png');
    await page.selectOption('#landscape-style', 'heatmap');
    assertClean('landscape');
  });

  test('a run is started, its progress reaches done, and its page shows the summary', { timeout: 400_000 }, async () => {
    phase = 'runs';
    await page.click('#tab-runs');
    await page.getByLabel('Name', { exact: true }).fill('browser test');
    await page.getByLabel('Repetitions per agent').fill('2');
    await page.getByLabel('Steps per trajectory').fill('4');
    const request = JSON.parse(await page.inputValue('#run-raw'));
    assert.equal(request.preset, 'kouw2024');
    assert.equal(request.repetitions, 2);
    assert.equal(request.scenario.steps, 4);
    await page.click('#run-submit');
    const card = page.locator('.progress-card').first();
    await card.waitFor();
    const runId = await card.getAttribute('data-run-id');
    assert.ok(runId);
    await page.waitForFunction((id) => {
      const c = document.querySelector(`.progress-card[data-run-id="${CSS.escape(id)}"]`);
      return c && ['done', 'failed', 'cancelled'].includes(c.dataset.status);
    }, runId, { timeout: 300_000, polling: 200 });
    assert.equal(await card.getAttribute('data-status'), 'done', await card.innerText());
    const bar = card.locator('progress');
    const [value, max] = await bar.evaluate((b) => [b.value, b.max]);
    assert.equal(value, max);
    const direct = await apiJson(base, 'GET', `v1/runs/${encodeURIComponent(runId)}`);
    assert.equal(direct.status, 200);
    assert.equal(direct.body.status, 'done');
    assert.equal(max, direct.body.progress.total);
    // The list shows it, newest first.
    await page.click('#runs-refresh');
    const first = page.locator('#runs-table tbody tr').first();
    await page.waitForFunction((id) => {
      const tr = document.querySelector('#runs-table tbody tr');
      return tr && tr.dataset.runId === id && /done/.test(tr.innerText);
    }, runId);
    assert.match(await first.innerText(), /browser test/);
    await shot('runs.png');

    // The run page: summary table equal to the API's summary.
    await card.getByRole('link', { name: 'Open' }).click();
    await page.waitForFunction(() => document.querySelectorAll('#run-summary-table tbody tr[data-agent]').length > 0);
    const summary = summaryByAgent(direct.body.summary);
    const agents = Object.keys(summary);
    assert.deepEqual(agents.sort(), ['EFE1', 'EFE2', 'EFER']);
    for (const agent of agents) {
      for (const metric of METRICS) {
        const cell = page.locator(`#run-summary-table tbody tr[data-agent="${agent}"] td[data-metric="${metric}"]`);
        const v = await cell.getAttribute('data-value');
        close(Number(v), summary[agent][metric], `${agent} ${metric}`);
        assert.notEqual((await cell.innerText()).trim(), '—');
      }
    }
    // Figure 3: one mean true trajectory per agent, in its colour, of steps + 1 points.
    await page.waitForFunction(() => (document.getElementById('run-plot').data || []).filter((t) => t.meta && t.meta.kind === 'mean-true').length === 3);
    const fig = await plotData('run-plot');
    for (const t of fig.filter((d) => d.meta && d.meta.kind === 'mean-true')) {
      assert.equal(t.line.color, AGENT_COLORS[t.meta.agent]);
      assert.equal(t.x.length, 5, `${t.meta.agent}: 4 steps give 5 positions`);
      const s = summary[t.meta.agent];
      const trueMean = (s.trajectory && s.trajectory.true_mean) || s.true_mean;
      if (Array.isArray(trueMean)) {
        closeArrays(t.x, trueMean.map((p) => p[0]), `${t.meta.agent} mean true x1`);
        closeArrays(t.y, trueMean.map((p) => p[1]), `${t.meta.agent} mean true x2`);
      }
    }
    assert.equal(fig.filter((d) => d.meta && d.meta.kind === 'ribbon').length, 3);
    assert.equal(fig.filter((d) => d.meta && d.meta.kind === 'mean-estimate').length, 3);
    // Without the summary's per-step arrays the page computes Figure 3 from the
    // stored trajectories, and gets the server's numbers.
    const trajs = await apiJson(base, 'GET', `v1/runs/${encodeURIComponent(runId)}/trajectories`);
    assert.equal(trajs.status, 200);
    for (const agent of agents) {
      const mine = trajs.body.trajectories.filter((t) => t.agent === agent);
      assert.equal(mine.length, 2);
      const { mean, se } = meanAndSe(mine.map((t) => t.true_states.map((x) => [x[0], x[1]])));
      const tj = summary[agent].trajectory;
      if (tj && Array.isArray(tj.true_mean)) {
        mean.forEach((m, k) => { close(m[0], tj.true_mean[k][0], `${agent} mean x1 at ${k}`); close(m[1], tj.true_mean[k][1], `${agent} mean x2 at ${k}`); });
        se.forEach((e, k) => [0, 1].forEach((c) => assert.ok(Math.abs(e[c] - (tj.true_se[k][c] ?? 0)) < 1e-9, `${agent} se at ${k}: ${e[c]} vs ${tj.true_se[k][c]}`)));
      }
    }
    const runUrl = `${base}/v1/runs/${encodeURIComponent(runId)}`;
    await page.route(runUrl, async (route) => {
      const res = await route.fetch();
      const body = await res.json();
      for (const v of Object.values(summaryByAgent(body.summary))) { delete v.trajectory; delete v.true_mean; delete v.true_se; delete v.estimate_mean; delete v.estimate_se; }
      await route.fulfill({ response: res, json: body });
    });
    await page.click('.back-link');
    await page.waitForFunction(() => !document.getElementById('runs-list-view').hidden);
    await page.goto(`${base}/#runs/${encodeURIComponent(runId)}`);
    await page.waitForFunction(() => (document.getElementById('run-plot').data || []).filter((t) => t.meta && t.meta.kind === 'mean-true' && t.meta.source === 'trajectories').length === 3);
    for (const t of (await plotData('run-plot')).filter((d) => d.meta && d.meta.kind === 'mean-true')) {
      const tj = summary[t.meta.agent].trajectory;
      if (tj && Array.isArray(tj.true_mean)) {
        closeArrays(t.x, tj.true_mean.map((p) => p[0]), `${t.meta.agent} computed mean true x1`);
        closeArrays(t.y, tj.true_mean.map((p) => p[1]), `${t.meta.agent} computed mean true x2`);
      }
    }
    await page.unroute(runUrl);

    // Individual repetitions on demand: 2 per agent.
    await page.check('#run-show-reps');
    await page.waitForFunction(() => (document.getElementById('run-plot').data || []).filter((t) => t.meta && t.meta.kind === 'repetitions').length === 3);
    const reps = (await plotData('run-plot')).filter((d) => d.meta && d.meta.kind === 'repetitions');
    for (const r of reps) assert.equal(r.x.filter((x) => x === null).length, 2, `${r.meta.agent}: two repetitions drawn`);
    await shot('run.png');

    // Downloads: the JSON holds the run and its trajectories; the CSV a row per step.
    const [json] = await Promise.all([page.waitForEvent('download'), page.click('#run-download-json')]);
    const jsonBody = JSON.parse(readFileSync(await json.path(), 'utf8'));
    assert.equal(String(jsonBody.run.id), runId);
    assert.equal(jsonBody.trajectories.length, 6);
    const [csv] = await Promise.all([page.waitForEvent('download'), page.click('#run-download-csv')]);
    const lines = readFileSync(await csv.path(), 'utf8').trim().split('\n');
    assert.match(lines[0], /^agent,repetition,step,true_x1/);
    assert.equal(lines.length, 1 + 6 * 5);

    // Delete with confirmation: cancelling keeps the run.
    await page.click('#run-delete');
    await page.locator('#confirm-dialog').waitFor({ state: 'visible' });
    await shot('run-delete.png');
    await page.keyboard.press('Escape');
    await page.locator('#confirm-dialog').waitFor({ state: 'hidden' });
    assert.equal((await apiJson(base, 'GET', `v1/runs/${encodeURIComponent(runId)}`)).status, 200, 'cancel keeps the run');
    await page.click('#run-delete');
    await page.locator('#confirm-dialog').waitFor({ state: 'visible' });
    await page.click('#confirm-ok');
    await page.waitForFunction(() => window.location.hash === '#runs');
    const gone = await apiJson(base, 'GET', `v1/runs/${encodeURIComponent(runId)}`);
    assert.equal(gone.status, 404);
    await page.waitForFunction((id) => !document.querySelector(`#runs-table tbody tr[data-run-id="${CSS.escape(id)}"]`), runId);
    assertClean('runs');
  });

  test('the list of runs is paged, newest first', { timeout: 300_000 }, async () => {
    phase = 'paging';
    const ids = [];
    for (let i = 1; i <= 11; i++) {
      const r = await apiJson(base, 'POST', 'v1/runs', {
        name: `paging ${String(i).padStart(2, '0')}`, preset: 'kouw2024', agents: ['EFE1'], repetitions: 1, seed: i, scenario: { steps: 1 },
      });
      assert.equal(r.status, 202, JSON.stringify(r.body));
      ids.push(r.body.id);
    }
    await page.click('#tab-runs');
    await page.click('#runs-refresh');
    await page.waitForFunction(() => document.querySelectorAll('#runs-table tbody tr').length === 10);
    const names = await page.$$eval('#runs-table tbody tr th a', (as) => as.map((a) => a.textContent));
    assert.deepEqual(names, Array.from({ length: 10 }, (_, k) => `paging ${String(11 - k).padStart(2, '0')}`));
    assert.equal(await page.isDisabled('#runs-prev'), true);
    assert.equal(await page.isDisabled('#runs-next'), false);
    assert.match(await page.innerText('#runs-page'), /page 1 of 2/);
    await page.click('#runs-next');
    await page.waitForFunction(() => /page 2/.test(document.getElementById('runs-page').textContent));
    const rest = await page.$$eval('#runs-table tbody tr th a', (as) => as.map((a) => a.textContent));
    assert.deepEqual(rest, ['paging 01']);
    assert.equal(await page.isDisabled('#runs-next'), true);
    await page.click('#runs-prev');
    await page.waitForFunction(() => /page 1/.test(document.getElementById('runs-page').textContent));
    // Wait for the tiny runs to end so that nothing runs behind the next test.
    const deadline = Date.now() + 240_000;
    for (const id of ids) {
      for (;;) {
        const r = await apiJson(base, 'GET', `v1/runs/${encodeURIComponent(id)}`);
        if (['done', 'failed', 'cancelled'].includes(r.body.status)) break;
        assert.ok(Date.now() < deadline, `run ${id} did not end`);
        await new Promise((res) => setTimeout(res, 200));
      }
    }
    await page.click('#runs-refresh');
    await page.waitForFunction(() => [...document.querySelectorAll('#runs-table tbody tr')].every((tr) => /done/.test(tr.innerText)));
    await shot('runs-paged.png');
    assertClean('paging');
  });

  test('an agent stepped by a robot is listed and drawn live, with a step slider', { timeout: 180_000 }, async () => {
    phase = 'agents';
    const created = await apiJson(base, 'POST', 'v1/agents', {
      name: 'web robot',
      model: { dynamics: { preset: 'double_integrator_2d', dt: 0.5, sigma: [0.1, 0.1] },
        sensor: { type: 'range_bearing', station: [0, 0], R: [[1e-6, 0], [0, 1e-6]] } },
      belief: { mean: [0, -1, 0, 0], cov: [[0.5, 0, 0, 0], [0, 0.5, 0, 0], [0, 0, 0.5, 0], [0, 0, 0, 0.5]] },
      goal: { state: [0, 1, 0, 0], cov: [[0.5, 0], [0, 0.5]] },
      objective: { agent: 'EFE2', wrap_angles: false }, horizon: 5,
      solver: { strategy: 'single', time_limit_ms: 0 },
    });
    assert.equal(created.status, 201, JSON.stringify(created.body));
    const id = created.body.id;
    // The robot: the paper's double integrator, its true state reported.
    let x = [0, -1, 0, 0];
    let u = created.body.control;
    const answers = [];
    const stepRobot = async (k) => {
      for (let a = 0; a < 2; a++) { x[a] += 0.5 * x[a + 2] + 0.125 * u[a]; x[a + 2] += 0.5 * u[a]; }
      const y = [Math.hypot(x[0], x[1]), Math.atan2(x[1], x[0])];
      const r = await apiJson(base, 'POST', `v1/agents/${id}/steps`, { index: k, observation: k === 3 ? null : y, true_state: x });
      assert.equal(r.status, 200, JSON.stringify(r.body));
      u = r.body.control;
      answers.push(r.body);
    };
    for (let k = 1; k <= 4; k++) await stepRobot(k);
    await page.click('#tab-agents');
    await page.waitForFunction(() => [...document.querySelectorAll('#agents-table tbody a')].some((a) => a.textContent === 'web robot'));
    await page.click('#agents-table tbody a >> text=web robot');
    await page.waitForFunction(() => document.getElementById('agent-picture').dataset.steps === '5');
    // The believed path is the answers' beliefs; one ellipse per step.
    const beliefs = await page.evaluate(() => {
      const gd = document.getElementById('agent-path-plot');
      return { belief: gd.data.find((t) => t.meta && t.meta.kind === 'belief'), ellipses: gd.data.filter((t) => t.meta && t.meta.kind === 'ellipse').length,
        truth: gd.data.find((t) => t.meta && t.meta.kind === 'true'), plan: gd.data.find((t) => t.meta && t.meta.kind === 'plan') };
    });
    closeArrays(beliefs.belief.x.slice(1), answers.map((a) => a.belief.mean[0]), 'belief x1');
    closeArrays(beliefs.belief.y.slice(1), answers.map((a) => a.belief.mean[1]), 'belief x2');
    assert.equal(beliefs.ellipses, 5);
    assert.equal(beliefs.truth.x.length, 4);
    assert.equal(beliefs.plan.x.length, 6);  // the belief and the 5 planned steps
    // It follows new steps while shown (polling).
    for (let k = 5; k <= 7; k++) await stepRobot(k);
    await page.waitForFunction(() => document.getElementById('agent-picture').dataset.steps === '8', null, { timeout: ACTION_MS });
    assert.match(await page.innerText('#agent-step-label'), /step 7 of 7/);
    const controls = await plotData('agent-controls-plot');
    closeArrays(controls[0].y.slice(1), answers.map((a) => a.control[0]), 'controls u1');
    // The slider goes back in time.
    await page.$eval('#agent-step', (el) => { el.value = '3'; el.dispatchEvent(new Event('input')); });
    await page.waitForFunction(() => /step 3 of 7/.test(document.getElementById('agent-step-label').textContent));
    assert.match(await page.innerText('#agent-step-table'), /none \(predict only\)/);
    await shot('dashboard-agent.png');
    assertClean('agents');
  });

  test('a validation error is shown at the field its JSON pointer names', { timeout: 120_000 }, async () => {
    phase = 'validation';
    await page.click('#tab-plan');
    const horizon = page.getByLabel('Horizon (steps)');
    await horizon.fill('0');
    const request = JSON.parse(await page.inputValue('#plan-raw'));
    assert.equal(request.horizon, 0);
    const direct = await apiJson(base, 'POST', 'v1/plan', request);
    assert.equal(direct.status, 422);
    assert.equal(direct.body.error.path, '/horizon');
    await page.click('#plan-submit');
    const err = page.locator('.field[data-path="/horizon"] .field-error');
    await page.waitForFunction(() => document.querySelector('.field[data-path="/horizon"] .field-error').textContent.trim() !== '');
    assert.equal((await err.innerText()).trim(), direct.body.error.message);
    assert.equal(await horizon.getAttribute('aria-invalid'), 'true');
    assert.equal(await page.evaluate(() => document.activeElement && document.activeElement.dataset.path), '/horizon', 'the field gets the focus');
    await shot('validation.png');

    // A covariance that is symmetric but not positive definite.
    await horizon.fill('5');
    await page.locator('#plan-form').getByLabel('Covariance (4 x 4)').fill('1 2 0 0\n2 1 0 0\n0 0 1 0\n0 0 0 1');
    const bad = JSON.parse(await page.inputValue('#plan-raw'));
    const d2 = await apiJson(base, 'POST', 'v1/plan', bad);
    assert.equal(d2.status, 422);
    assert.ok(d2.body.error.path.startsWith('/belief/cov'), d2.body.error.path);
    await page.click('#plan-submit');
    await page.waitForFunction(() => document.querySelector('.field[data-path="/belief/cov"] .field-error').textContent.trim() !== '');
    assert.equal((await page.innerText('.field[data-path="/belief/cov"] .field-error')).trim(), d2.body.error.message);
    assert.equal((await page.innerText('.field[data-path="/horizon"] .field-error')).trim(), '', 'the old message is gone');
    await shot('validation-cov.png');

    // Edited as raw JSON: the form follows, and an error at a pointer no field
    // stands for (an unknown member) is shown at the JSON editor.
    await page.click('#plan-reset');
    await page.click('#plan-raw-details summary');
    const raw = JSON.parse(await page.inputValue('#plan-raw'));
    raw.horizon = 3;
    raw.bogus = 1;
    await page.fill('#plan-raw', JSON.stringify(raw, null, 2));
    assert.equal(await horizon.inputValue(), '3');
    const d3 = await apiJson(base, 'POST', 'v1/plan', raw);
    assert.equal(d3.status, 422);
    await page.click('#plan-submit');
    await page.waitForFunction(() => document.getElementById('plan-raw-error').textContent.trim() !== '');
    const rawError = await page.innerText('#plan-raw-error');
    assert.ok(rawError.includes(d3.body.error.message) && rawError.includes(d3.body.error.path), rawError);
    await shot('validation-raw.png');

    // Only the three rejected plans failed, and nothing else.
    const { bad: badResp, failed } = problems('validation');
    assert.deepEqual(failed, []);
    assert.equal(badResp.length, 3, JSON.stringify(badResp));
    assert.ok(badResp.every((r) => r.status === 422 && r.url.endsWith('/v1/plan')), JSON.stringify(badResp));
    const { console: errs } = problems('validation');
    assert.ok(errs.every((e) => /422/.test(e.text)), JSON.stringify(errs));
    assert.deepEqual(pageErrors, []);
    // Without the unknown member the same JSON plans 3 steps: the page recovers.
    phase = 'recover';
    delete raw.bogus;
    await page.fill('#plan-raw', JSON.stringify(raw));
    await page.click('#plan-submit');
    await page.waitForFunction(() => (document.getElementById('plan-plot').data || []).some((t) => t.meta && t.meta.kind === 'plan-means'));
    const means = (await plotData('plan-plot')).find((t) => t.meta && t.meta.kind === 'plan-means');
    assert.equal(means.x.length, 3);
    assert.equal((await page.innerText('#plan-raw-error')).trim(), '');
    assert.equal((await page.innerText('.field[data-path="/belief/cov"] .field-error')).trim(), '');
    assertClean('recover');
  });
  test('every sensor of GET /v1/capabilities plans from the form, with exactly its own fields', { timeout: 300_000 }, async () => {
    phase = 'sensors';
    await page.click('#tab-plan');
    await page.click('#plan-reset');
    await page.click('#plan-clear');
    const caps = (await apiJson(base, 'GET', 'v1/capabilities')).body;
    const typeSelect = page.locator('#plan-form .field[data-path="/model/sensor/type"] select');
    const dynSelect = page.locator('#plan-form .field[data-path="/model/dynamics#choice"] select');
    // The choices are the server's, none from a list in web/.
    const offered = await typeSelect.evaluate((s) => [...s.options].map((o) => o.value));
    assert.deepEqual(offered, caps.sensors.map((t) => t.name));
    assert.deepEqual(await dynSelect.evaluate((s) => [...s.options].map((o) => o.value)), [...caps.dynamics_presets.map((p) => p.name), 'matrices']);
    let plans = 0;
    for (const t of caps.sensors) {
      const needs3d = t.reads.some((g) => g.dim === 3);
      const preset = caps.dynamics_presets.find((p) => p.state.position_indices.length === (needs3d ? 3 : 2));
      await dynSelect.selectOption(preset.name);
      await typeSelect.selectOption(t.name);
      const req = JSON.parse(await page.inputValue('#plan-raw'));
      const s = req.model.sensor;
      const allowed = new Set(['type', 'R', 'min_range', ...t.parameters.map((p) => p.name), ...t.reads.map((g) => g.parameter)]);
      assert.deepEqual(Object.keys(s).filter((k) => !allowed.has(k)), [], `${t.name}: fields of another sensor are left in the request`);
      for (const p of t.parameters.filter((q) => q.required)) assert.ok(s[p.name] !== undefined, `${t.name}: required ${p.name}`);
      // R and the goal covariance have the sensor's output dimension.
      const per = t.output.names.length;
      const dy = t.output.per_station ? per * s.stations.length : per;
      assert.equal(s.R.length, dy, `${t.name}: R is ${s.R.length} x ${s.R.length}, D_y = ${dy}`);
      assert.ok(s.R.every((row) => row.length === dy));
      assert.equal(req.goal.cov.length, dy);
      assert.equal(req.belief.mean.length, preset.state.dim);
      assert.equal(req.control_bounds.lower.length, preset.control_dim);
      // Only the fields of this sensor are visible.
      const visible = await page.$$eval('#plan-form .field[data-path^="/model/sensor/"]:not([hidden])', (els) => els.map((e) => e.dataset.path.split('/').pop()));
      assert.deepEqual(visible.filter((k) => !allowed.has(k)), [], `${t.name}: visible fields ${visible}`);
      await page.click('#plan-submit');
      plans += 1;
      await page.waitForFunction((n) => (document.getElementById('plan-plot').data || []).filter((tr) => tr.meta && tr.meta.kind === 'plan-means').length === n
        || document.getElementById('plan-form-error').hidden === false, plans, { timeout: 120_000 });
      assert.equal(await page.isHidden('#plan-form-error'), true, `${t.name}: ${await page.innerText('#plan-form-error')}`);
      // The controls plot is drawn after the plane's: wait for this plan's bars.
      await page.waitForFunction(() => (document.getElementById('plan-controls').data || []).some((d) => d.meta && d.meta.kind === 'plan-control'), null, { timeout: 60_000 });
      // The state labels and every control are plotted.
      const ctl = await plotData('plan-controls');
      // The newest plan's bars (plan ids count every plan of the page, not of this test).
      const newest = Math.max(...ctl.filter((d) => d.meta && d.meta.kind === 'plan-control').map((d) => d.meta.plan));
      const comps = new Set(ctl.filter((d) => d.meta && d.meta.kind === 'plan-control' && d.meta.plan === newest).map((d) => d.meta.component));
      assert.equal(comps.size, preset.control_dim, `${t.name}: ${comps.size} controls plotted`);
      const meanLabel = await page.locator('#plan-form .field[data-path="/belief/mean"] label').innerText();
      assert.ok(meanLabel.includes(preset.state.dim === 6 ? 'x1, x2, x3, v1, v2, v3' : 'x1, x2, v1, v2'), meanLabel);
      if (needs3d) await shot('plan-3d.png');
    }
    await dynSelect.selectOption('double_integrator_2d');
    assertClean('sensors');
  });

  test('stations, start and goal are placed by clicking and dragging on the plot', { timeout: 180_000 }, async () => {
    phase = 'placement';
    await page.click('#tab-plan');
    await page.click('#plan-reset');
    await page.click('#plan-clear');
    await page.locator('#plan-form .field[data-path="/model/sensor/type"] select').selectOption('beacons');
    let req = JSON.parse(await page.inputValue('#plan-raw'));
    assert.deepEqual(req.model.sensor.stations, [[0, 0]]);
    // Pixel of a data point on the plan plot, from Plotly's own axes.
    const pixel = (x, y) => page.evaluate(([px, py]) => {
      const gd = document.getElementById('plan-plot');
      const fl = gd._fullLayout;
      const r = gd.getBoundingClientRect();
      return [r.left + fl.xaxis._offset + fl.xaxis.l2p(px), r.top + fl.yaxis._offset + fl.yaxis.l2p(py)];
    }, [x, y]);
    await page.selectOption('#plan-place', 'station:new');
    const [cx, cy] = await pixel(1, 0.5);
    await page.mouse.click(cx, cy);
    await page.waitForFunction(() => JSON.parse(document.getElementById('plan-raw').value).model.sensor.stations.length === 2);
    req = JSON.parse(await page.inputValue('#plan-raw'));
    const placed = req.model.sensor.stations[1];
    assert.ok(Math.abs(placed[0] - 1) < 0.05 && Math.abs(placed[1] - 0.5) < 0.05, `station placed at ${placed}`);
    assert.equal(req.model.sensor.R.length, 4, 'R grows to 4 x 4 with the second station');
    assert.equal(req.goal.cov.length, 4, 'so does the goal covariance');
    assert.equal(await page.inputValue('#plan-place'), 'station:1', 'the new station is the one placed next');
    // Drag the start from where it is to (-1, -0.5).
    await page.selectOption('#plan-place', 'start');
    const [sx, sy] = await pixel(0, -1);
    const [tx, ty] = await pixel(-1, -0.5);
    await page.mouse.move(sx, sy);
    await page.mouse.down();
    await page.mouse.move((sx + tx) / 2, (sy + ty) / 2, { steps: 4 });
    await page.mouse.move(tx, ty, { steps: 4 });
    await page.mouse.up();
    req = JSON.parse(await page.inputValue('#plan-raw'));
    assert.ok(Math.abs(req.belief.mean[0] + 1) < 0.05 && Math.abs(req.belief.mean[1] + 0.5) < 0.05, `start dragged to ${req.belief.mean}`);
    const start = (await plotData('plan-plot')).find((d) => d.meta && d.meta.kind === 'start');
    close(start.x[0], req.belief.mean[0], 'start marker x1');
    // The goal too, and the field shows it.
    await page.selectOption('#plan-place', 'goal');
    const [gx, gy] = await pixel(0.5, 0.8);
    await page.mouse.click(gx, gy);
    req = JSON.parse(await page.inputValue('#plan-raw'));
    assert.ok(Math.abs(req.goal.state[0] - 0.5) < 0.05 && Math.abs(req.goal.state[1] - 0.8) < 0.05, `goal at ${req.goal.state}`);
    assert.match(await page.inputValue('#plan-form .field[data-path="/goal/state"] input'), new RegExp(`^${req.goal.state[0]}, ${req.goal.state[1]}`));
    await page.selectOption('#plan-place', '');
    await page.click('#plan-submit');
    await page.waitForFunction(() => (document.getElementById('plan-plot').data || []).some((t) => t.meta && t.meta.kind === 'plan-means'));
    assert.equal(await page.isHidden('#plan-form-error'), true, await page.innerText('#plan-form-error'));
    await shot('plan-placement.png');
    assertClean('placement');
  });

  test('the Plan view\'s set-up runs as a Monte Carlo run, and a repetition plays step by step', { timeout: 400_000 }, async () => {
    phase = 'custom-run';
    await page.click('#tab-plan');
    await page.click('#plan-to-run');
    await page.waitForFunction(() => window.location.hash === '#runs');
    const presetChoice = page.locator('#run-form .field[data-path="/preset#choice"] select');
    // Every preset of the API, and a set-up of your own (chosen now).
    const doc = (await apiJson(base, 'GET', 'v1/openapi.json')).body;
    const offered = await presetChoice.evaluate((s) => [...s.options].map((o) => o.value));
    assert.deepEqual(offered, [...doc.components.schemas.RunRequest.properties.preset.enum, 'custom']);
    assert.equal(await presetChoice.inputValue(), 'custom');
    await page.getByLabel('Repetitions per agent').fill('2');
    await page.getByLabel('Steps per trajectory').fill('3');
    const request = JSON.parse(await page.inputValue('#run-raw'));
    assert.equal(request.preset, undefined);
    assert.equal(request.scenario.model.sensor.type, 'beacons', 'the Plan view\'s sensor came along');
    await page.click('#run-submit');
    const card = page.locator('.progress-card').first();
    await card.waitFor();
    const runId = await card.getAttribute('data-run-id');
    await page.waitForFunction((id) => {
      const c = document.querySelector(`.progress-card[data-run-id="${CSS.escape(id)}"]`);
      return c && ['done', 'failed', 'cancelled'].includes(c.dataset.status);
    }, runId, { timeout: 300_000, polling: 200 });
    assert.equal(await card.getAttribute('data-status'), 'done', await card.innerText());
    await card.getByRole('link', { name: 'Open' }).click();
    await page.waitForFunction(() => (document.getElementById('run-plot').data || []).some((t) => t.meta && t.meta.kind === 'mean-true'));
    const fig = await plotData('run-plot');
    assert.equal(fig.filter((d) => d.meta && d.meta.kind === 'station').length, 1);
    assert.equal(fig.find((d) => d.meta && d.meta.kind === 'station').x.length, 2, 'both stations are drawn');
    assert.equal(fig.filter((d) => d.meta && d.meta.kind === 'goal').length, 1, 'the goal is marked');
    // Play repetition 2 of the agent: one trial fetched alone.
    const agent = await page.inputValue('#run-play-agent');
    await page.fill('#run-play-rep', '2');
    const [trialRes] = await Promise.all([
      page.waitForResponse((r) => r.url().includes('/trajectories?') && r.url().includes('rep=1')),
      page.click('#run-play-load'),
    ]);
    assert.ok(trialRes.url().includes('limit=1'));
    await page.locator('#run-playback').waitFor({ state: 'visible' });
    const trial = (await apiJson(base, 'GET', `v1/runs/${encodeURIComponent(runId)}/trajectories?agent=${encodeURIComponent(agent)}&rep=1`)).body.trajectories[0];
    assert.equal(await page.getAttribute('#run-play-step', 'max'), String(trial.true_states.length - 1));
    await page.locator('#run-play-step').fill('2');
    await page.waitForFunction(() => (document.getElementById('run-playback-plot').data || []).some((t) => t.meta && t.meta.kind === 'playback-planned' && t.meta.step === 2));
    const pb = await plotData('run-playback-plot');
    const planned = pb.find((d) => d.meta && d.meta.kind === 'playback-planned');
    closeArrays(planned.x.slice(1), trial.planned[2].map((m) => m[0]), 'planned horizon x1 at step 2');
    closeArrays(planned.y.slice(1), trial.planned[2].map((m) => m[1]), 'planned horizon x2 at step 2');
    const truth = pb.find((d) => d.meta && d.meta.kind === 'playback-true');
    close(truth.x[0], trial.true_states[2][0], 'true x1 at step 2');
    const belief = pb.find((d) => d.meta && d.meta.kind === 'playback-estimate');
    close(belief.y[0], trial.estimates[2].mean[1], 'belief mean x2 at step 2');
    assert.match(await page.innerText('#run-play-text'), /observation at step 2: range_1 = /);
    // Play runs to the last step and stops.
    await page.locator('#run-play-step').fill('0');
    await page.click('#run-play-button');
    await page.waitForFunction(() => document.getElementById('run-play-button').textContent === 'Play'
      && document.getElementById('run-play-step').value === document.getElementById('run-play-step').max, null, { timeout: 20_000 });
    await shot('run-playback.png');
    // Export the figure's data as CSV from its mode bar (at step 2, where a
    // horizon was planned; the last step plans none).
    await page.locator('#run-play-step').fill('2');
    await page.waitForFunction(() => (document.getElementById('run-playback-plot').data || []).some((t) => t.meta && t.meta.kind === 'playback-planned'));
    await page.hover('#run-playback-plot');
    const [csv] = await Promise.all([page.waitForEvent('download'), page.click('#run-playback-plot .modebar-btn[data-title="Download the data as CSV"]')]);
    const lines = readFileSync(await csv.path(), 'utf8').trim().split('\n');
    assert.equal(lines[0], 'trace,kind,index,x,y,z');
    assert.ok(lines.some((l) => l.includes('playback-planned')), 'the CSV holds the planned horizon');
    const [svg] = await Promise.all([page.waitForEvent('download'), page.click('#run-playback-plot .modebar-btn[data-title="Download as SVG"]')]);
    assert.match(readFileSync(await svg.path(), 'utf8').slice(0, 400), /<svg/);
    await apiJson(base, 'DELETE', `v1/runs/${encodeURIComponent(runId)}`);
    assertClean('custom-run');
  });

  test('the Accuracy view shows the moments of /v1/moments side by side and the error map', { timeout: 300_000 }, async () => {
    phase = 'accuracy';
    await page.click('#tab-accuracy');
    await page.getByLabel('Samples', { exact: true }).fill('20000');
    await page.click('#accuracy-submit');
    await page.waitForFunction(() => document.querySelectorAll('#accuracy-error-table tbody tr').length > 0, null, { timeout: 120_000 });
    const request = JSON.parse(await page.inputValue('#accuracy-raw'));
    const direct = await apiJson(base, 'POST', 'v1/moments', request);
    assert.equal(direct.status, 200, JSON.stringify(direct.body));
    const caps = (await apiJson(base, 'GET', 'v1/capabilities')).body;
    assert.deepEqual(Object.keys(direct.body.approximations), caps.approximations.map((a) => a.name));
    for (const [name, a] of Object.entries(direct.body.approximations)) {
      if (a.failure) continue;
      close(Number(await page.getAttribute(`#accuracy-error-table tr[data-approximation="${name}"] td[data-metric="kl"]`, 'data-value')), a.error.kl, `${name} KL`);
      close(Number(await page.getAttribute(`#accuracy-table tr[data-moment="mean/1"] td[data-column="${name}"]`, 'data-value')), a.mean[1], `${name} bearing mean`);
      close(Number(await page.getAttribute(`#accuracy-table tr[data-moment="cov/0/1"] td[data-column="${name}"]`, 'data-value')), a.cov[0][1], `${name} cov`);
    }
    close(Number(await page.getAttribute('#accuracy-table tr[data-moment="ambiguity"] td[data-column="reference"]', 'data-value')), direct.body.reference.ambiguity, 'reference ambiguity');
    const ell = (await plotData('accuracy-plot')).filter((d) => d.meta && d.meta.kind === 'moment-mean');
    const refMean = ell.find((d) => d.meta.approximation === 'reference');
    close(refMean.x[0], direct.body.reference.mean[0], 'reference mean drawn');
    // The error map: a small grid.
    await page.locator('#accuracy-map-form').getByLabel('points', { exact: true }).first().fill('9');
    await page.locator('#accuracy-map-form').getByLabel('points', { exact: true }).nth(1).fill('7');
    await page.getByLabel('Reference samples per point').fill('500');
    await page.click('#accuracy-map-submit');
    await page.waitForFunction(() => (document.getElementById('accuracy-map').data || []).filter((t) => t.meta && t.meta.kind === 'error-map').length > 0, null, { timeout: 180_000 });
    const mapData = (await plotData('accuracy-map')).filter((d) => d.meta && d.meta.kind === 'error-map');
    const mapReq = {
      model: request.model, cov: request.belief.cov, base_state: request.belief.mean, x: { min: -1.5, max: 1.5, n: 9 }, y: { min: -1.5, max: 1.5, n: 7 },
      values: 'kl_to_reference', objectives: caps.approximations.map((a) => ({ name: a.name, approximation: a.name })), reference: { samples: 500 },
    };
    const map = await apiJson(base, 'POST', 'v1/landscape', mapReq);
    assert.equal(map.status, 200, JSON.stringify(map.body));
    assert.equal(map.body.values_kind, 'kl_to_reference');
    assert.equal(mapData.length, caps.approximations.length);
    for (const t of mapData) {
      const z = map.body.values[t.meta.objective];
      z.forEach((col, i) => col.forEach((v, j) => {
        if (typeof v === 'number' && v > 0) close(t.z[i][j], Math.log10(v), `${t.meta.objective} log10 KL at ${i},${j}`);
      }));
    }
    await shot('accuracy.png');
    assertClean('accuracy');
  });

});

describe('efeplan dashboard with an API key', { skip: skipReason }, () => {
  const key = `web-test-${process.pid}-${Date.now()}`;
  let server;
  let base;
  let context;
  let page;
  let dbDir;
  let profileDir;
  const pageErrors = [];

  before(async () => {
    dbDir = mkdtempSync(path.join(tmpdir(), 'efeplan-web-db-'));
    profileDir = mkdtempSync(path.join(tmpdir(), 'efeplan-web-chromium-'));
    server = startServer(dbDir, ['--api-key', key]);
    base = `http://127.0.0.1:${await server.ready}`;
    await waitHealthy(base);
    context = await launchBrowser(profileDir);
    page = context.pages()[0] || await context.newPage();
    page.setDefaultTimeout(ACTION_MS);
    page.on('pageerror', (err) => pageErrors.push(String(err)));
  });

  after(async () => {
    if (context) await context.close().catch(() => {});
    await stopServer(server);
    for (const d of [dbDir, profileDir]) if (d) rmSync(d, { recursive: true, force: true });
  });

  test('the page asks for the key once, keeps it for the session and sends it', { timeout: 120_000 }, async () => {
    const unauthorised = await apiJson(base, 'POST', 'v1/plan', { horizon: 5 });
    assert.equal(unauthorised.status, 401, 'the server enforces its key');
    const sent = [];
    page.on('request', (req) => { if (req.url().includes('/v1/')) sent.push(req.headers().authorization || ''); });
    await page.goto(`${base}/`, { waitUntil: 'load' });
    const dialog = page.locator('#key-dialog');
    await dialog.waitFor({ state: 'visible' });
    await page.getByRole('textbox', { name: 'API key' }).fill(key);
    await screenshot(page, 'api-key.png');
    await page.click('#key-dialog button[type="submit"]');
    await dialog.waitFor({ state: 'hidden' });
    assert.equal(await page.evaluate(() => sessionStorage.getItem('efeplan.apiKey')), key);
    await page.click('#plan-submit');
    await page.waitForFunction(() => (document.getElementById('plan-plot').data || []).some((t) => t.meta && t.meta.kind === 'plan-means'));
    // A reload in the same session does not ask again.
    await page.reload({ waitUntil: 'load' });
    await page.click('#plan-submit');
    await page.waitForFunction(() => (document.getElementById('plan-plot').data || []).some((t) => t.meta && t.meta.kind === 'plan-means'));
    assert.equal(await dialog.isVisible(), false);
    // Only the first requests (sent together at start-up, before the one
    // dialog was answered) went without the key; every later one has it.
    assert.equal(sent[0], '');
    const firstKeyed = sent.findIndex((h) => h !== '');
    assert.ok(firstKeyed >= 1 && firstKeyed <= 3, JSON.stringify(sent));
    assert.ok(sent.length > firstKeyed + 2 && sent.slice(firstKeyed).every((h) => h === `Bearer ${key}`), JSON.stringify(sent));
    assert.deepEqual(pageErrors, []);
  });
});

async function screenshot(page, name) {
  await page.waitForTimeout(300);
  await page.screenshot({ path: path.join(artifacts, name), fullPage: true });
}
