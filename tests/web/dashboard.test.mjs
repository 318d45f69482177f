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
  // Ticks exactly these agents in the Runs form (earlier flows leave others).
  const setRunAgents = async (names) => {
    const boxes = page.locator('#run-form .field[data-path="/agents"] input[type="checkbox"]');
    for (let i = 0; i < await boxes.count(); i++) {
      const box = boxes.nth(i);
      const want = names.includes(await box.getAttribute('value'));
      if (want !== await box.isChecked()) await box.click();
    }
    const agents = JSON.parse(await page.inputValue('#run-raw')).agents.map((a) => (typeof a === 'string' ? a : a.name));
    assert.deepEqual(agents.sort(), [...names].sort());
  };
  // Presses Start run and answers the new run's id, from the 202 itself (older
  // progress cards stay on the page).
  const submitRun = async () => {
    const [created] = await Promise.all([
      page.waitForResponse((r) => new URL(r.url()).pathname === '/v1/runs' && r.request().method() === 'POST'),
      page.click('#run-submit'),
    ]);
    assert.equal(created.status(), 202, await created.text());
    return (await created.json()).id;
  };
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

  test('the sweep and comparison helpers: linspace, numeric fields as pointers, config differences', async () => {
    const sweeps = await import(pathToFileURL(path.join(webRoot, 'js', 'sweeps.js')).href);
    const compare = await import(pathToFileURL(path.join(webRoot, 'js', 'run-compare.js')).href);
    const forms = await import(pathToFileURL(path.join(webRoot, 'js', 'forms.js')).href);
    // Evenly spaced, both ends exact, written as typed (0.1 + 0.2 is 0.3).
    assert.deepEqual(sweeps.linspace(0, 0.3, 4), [0, 0.1, 0.2, 0.3]);
    assert.deepEqual(sweeps.linspace(1e-6, 1e-4, 3), [1e-6, 5.05e-5, 1e-4]);
    assert.deepEqual(sweeps.linspace(2, 2, 1), [2]);
    assert.throws(() => sweeps.axisValues({ mode: 'linspace', from: '1', to: '2', n: '0' }), /how many points/);
    assert.deepEqual(sweeps.axisValues({ mode: 'list', list: '3, 5 8' }), [3, 5, 8]);
    // Every number of a config, as a pointer that reads it back (keys with / and ~ escaped).
    const config = { scenario: { horizon: 5, model: { sensor: { R: [[1e-6, 0], [0, 2e-6]] } } }, 'a/b~c': 7, name: 'x', flag: true };
    const fields = sweeps.numericFields(config);
    assert.deepEqual(fields.map(([p]) => p), ['/scenario/horizon', '/scenario/model/sensor/R/0/0', '/scenario/model/sensor/R/0/1', '/scenario/model/sensor/R/1/0', '/scenario/model/sensor/R/1/1', '/a~1b~0c']);
    for (const [p, v] of fields) assert.equal(forms.getAt(config, p), v, p);
    assert.equal(sweeps.shortPath('/scenario/model/sensor/R/0/0'), 'R/0/0');
    assert.equal(sweeps.shortPath('/scenario/constraints/keep_out/0/radius'), 'keep_out/0/radius');
    // Differences: a changed entry, an added member, nothing for equal ones.
    const d = compare.configDifferences([{ seed: 1, scenario: { steps: 3, horizon: 3 } }, { seed: 2, scenario: { steps: 3, horizon: 3, constraints: { keep_out: [] } } }]);
    assert.deepEqual(d, [{ path: '/seed', values: [1, 2] }, { path: '/scenario/constraints/keep_out', values: [undefined, '[]'] }]);
    assert.deepEqual(compare.configDifferences([{ a: [1, 2] }, { a: [1, 2] }]), []);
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
    await page.keyboard.press('ArrowLeft');
    await selected('tab-sweeps');
    await page.keyboard.press('ArrowRight');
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
    await page.click('#run-detail-view .back-link');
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
        truth: gd.data.find((t) => t.meta && t.meta.kind === 'true'), plan: gd.data.find((t) => t.meta && t.meta.kind === 'plan'),
        goal: gd.data.find((t) => t.meta && t.meta.kind === 'goal') };
    });
    // The goal marker sits at the goal's position (its state's x1, x2).
    assert.deepEqual([beliefs.goal.x[0], beliefs.goal.y[0]], [0, 1]);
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
    // The control term is drawn without its constant T (D_u / 2) log(2 pi / eta)
    // (eta = 1e-8, D_u = 2, T = 5): what is left, (eta / 2) sum |u|^2, is below 1e-7.
    const efe = await plotData('agent-efe-plot');
    const control = efe.find((t) => t.meta && t.meta.kind === 'control');
    const constant = 5 * (2 / 2) * (Math.log(2 * Math.PI) - Math.log(1e-8));
    assert.ok(Math.abs(control.meta.constant - constant) < 1e-9, `constant ${control.meta.constant}`);
    for (const v of control.y) assert.ok(v > -1e-9 && v < 1e-7, `control term without its constant: ${v}`);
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

  test('keep-out disks are placed on the plot, planned around, reported per step and carried into a run', { timeout: 400_000 }, async () => {
    phase = 'keep-out';
    await page.click('#tab-plan');
    await page.click('#plan-reset');
    await page.click('#plan-clear');
    const form = page.locator('#plan-form');
    const disksField = form.locator('.field[data-path="/constraints/keep_out"]');
    await disksField.getByRole('button', { name: 'Add a keep-out disk' }).click();
    let req = JSON.parse(await page.inputValue('#plan-raw'));
    assert.deepEqual(req.constraints.keep_out, [{ center: [0, 0], radius: 0.3 }]);
    const pixel = (x, y) => page.evaluate(([px, py]) => {
      const gd = document.getElementById('plan-plot');
      const fl = gd._fullLayout;
      const r = gd.getBoundingClientRect();
      return [r.left + fl.xaxis._offset + fl.xaxis.l2p(px), r.top + fl.yaxis._offset + fl.yaxis.l2p(py)];
    }, [x, y]);
    const drag = async ([ax, ay], [bx, by]) => {
      await page.mouse.move(ax, ay);
      await page.mouse.down();
      await page.mouse.move((ax + bx) / 2, (ay + by) / 2, { steps: 4 });
      await page.mouse.move(bx, by, { steps: 4 });
      await page.mouse.up();
    };
    // Drag the disk's centre from the station to (0.5, 0), then its rim to radius 0.2.
    await page.selectOption('#plan-place', 'keepout:0');
    await drag(await pixel(0, 0), await pixel(0.5, 0));
    req = JSON.parse(await page.inputValue('#plan-raw'));
    const c = req.constraints.keep_out[0].center;
    assert.ok(Math.abs(c[0] - 0.5) < 0.05 && Math.abs(c[1]) < 0.05, `centre dragged to ${c}`);
    await page.selectOption('#plan-place', 'keepout-radius:0');
    await drag(await pixel(c[0] + 0.25, c[1]), await pixel(c[0] + 0.2, c[1]));
    req = JSON.parse(await page.inputValue('#plan-raw'));
    assert.ok(Math.abs(req.constraints.keep_out[0].radius - 0.2) < 0.05, `radius dragged to ${req.constraints.keep_out[0].radius}`);
    // The disk drawn is the request's.
    const disk = (await plotData('plan-plot')).find((d) => d.meta && d.meta.kind === 'keep_out');
    const drawnR = Math.max(...disk.x) - req.constraints.keep_out[0].center[0];
    assert.ok(Math.abs(drawnR - req.constraints.keep_out[0].radius) < 1e-9, `drawn radius ${drawnR}`);
    // The typed field follows, and the maximum probability is typed.
    assert.match(await disksField.locator('textarea').inputValue(), new RegExp(`^${c[0]}  ${c[1]}  ${req.constraints.keep_out[0].radius}$`));
    await form.getByLabel(/Maximum probability of being in a disk/).fill('0.2');
    await page.selectOption('#plan-place', '');
    await page.click('#plan-submit');
    await page.waitForFunction(() => document.querySelectorAll('#plan-table tbody tr').length === 1);
    req = JSON.parse(await page.inputValue('#plan-raw'));
    assert.equal(req.constraints.max_probability, 0.2);
    const direct = await apiJson(base, 'POST', 'v1/plan', req);
    assert.equal(direct.status, 200, JSON.stringify(direct.body));
    const ko = direct.body.keep_out;
    assert.equal(direct.body.solver.status, 'converged', direct.body.solver.message);
    assert.ok(ko.satisfied && ko.largest_probability <= 0.2);
    const row = page.locator('#plan-table tbody tr').first();
    close(Number(await row.locator('td.num[data-value]').getAttribute('data-value')), ko.largest_probability, 'largest keep-out probability in the table');
    // Per step: the bound on the terms figure and in the hover of the means.
    const bars = await plotData('plan-bars');
    const pk = bars.find((d) => d.meta && d.meta.kind === 'keep-out-probability');
    closeArrays(pk.y, direct.body.steps.map((st) => st.keep_out_probability), 'per-step keep-out probability');
    assert.equal(bars.find((d) => d.meta && d.meta.kind === 'keep-out-limit').y[0], 0.2);
    const means = (await plotData('plan-plot')).find((d) => d.meta && d.meta.kind === 'plan-means');
    closeArrays(means.customdata.map((cd) => cd[1]), direct.body.steps.map((st) => st.keep_out_probability), 'hover keep-out probability');
    // A second disk on the start, typed: no plan can keep it, and the page says so.
    const text = await disksField.locator('textarea').inputValue();
    await disksField.locator('textarea').fill(`${text}\n0 -1 0.5`);
    await page.click('#plan-submit');
    await page.waitForFunction(() => document.querySelectorAll('#plan-table tbody tr').length === 2);
    const bad = page.locator('#plan-table tbody tr').nth(1);
    assert.equal(await bad.locator('td[data-status]').getAttribute('data-status'), 'infeasible');
    assert.match(await page.innerText('#plan-status'), /infeasible.*least-violating plan/);
    const badDirect = await apiJson(base, 'POST', 'v1/plan', JSON.parse(await page.inputValue('#plan-raw')));
    assert.equal(badDirect.body.solver.status, 'infeasible');
    close(Number(await bad.locator('td.num[data-value]').getAttribute('data-value')), badDirect.body.keep_out.largest_probability, 'infeasible plan\'s largest probability');
    assert.equal(await bad.locator('td.violated').count(), 1);
    await shot('plan-keep-out.png');
    // A radius the API refuses is shown at the disks' field.
    await disksField.locator('textarea').fill(`${text}\n0 -1 -0.5`);
    phase = 'keep-out-422';
    await page.click('#plan-submit');
    await page.waitForFunction(() => document.querySelector('#plan-form .field[data-path="/constraints/keep_out"]').classList.contains('has-error'));
    assert.match(await disksField.locator('.field-error').innerText(), /radius|positive|> ?0/i);
    // Two mistakes in one request: the answer lists both, and each shows at its field.
    const horizonField = form.locator('.field[data-path="/horizon"]');
    await horizonField.locator('input').fill('0');
    await page.click('#plan-submit');
    await page.waitForFunction(() => document.querySelector('#plan-form .field[data-path="/horizon"]').classList.contains('has-error'));
    const twice = await apiJson(base, 'POST', 'v1/plan', JSON.parse(await page.inputValue('#plan-raw')));
    assert.equal(twice.status, 422);
    const byPointer = Object.fromEntries(twice.body.error.details.map((d) => [d.path, d.message]));
    assert.equal(await horizonField.locator('.field-error').innerText(), byPointer['/horizon']);
    assert.equal(await disksField.locator('.field-error').innerText(), byPointer['/constraints/keep_out/1/radius']);
    assert.equal(await disksField.evaluate((el) => el.classList.contains('has-error')), true);
    await horizonField.locator('input').fill('5');
    phase = 'keep-out';
    // Remove the second disk with its button.
    await disksField.getByRole('button', { name: /Remove keep-out disk 2/ }).click();
    req = JSON.parse(await page.inputValue('#plan-raw'));
    assert.equal(req.constraints.keep_out.length, 1);

    // The set-up as a run: the disk goes with it, the run page draws it and
    // reports each agent's collision fraction; so does the list's headline.
    await page.click('#plan-to-run');
    await page.waitForFunction(() => window.location.hash === '#runs');
    await page.getByLabel('Repetitions per agent').fill('3');
    await page.getByLabel('Steps per trajectory').fill('4');
    const runReq = JSON.parse(await page.inputValue('#run-raw'));
    assert.deepEqual(runReq.scenario.constraints, req.constraints);
    const scen = (await plotData('run-scenario-plot')).find((d) => d.meta && d.meta.kind === 'keep_out');
    assert.ok(scen, 'the run form\'s set-up draws the disk');
    const runId = await submitRun();
    const card = page.locator(`.progress-card[data-run-id="${runId}"]`);
    await card.waitFor();
    await page.waitForFunction((id) => {
      const el = document.querySelector(`.progress-card[data-run-id="${CSS.escape(id)}"]`);
      return el && ['done', 'failed', 'cancelled'].includes(el.dataset.status);
    }, runId, { timeout: 300_000, polling: 200 });
    assert.equal(await card.getAttribute('data-status'), 'done', await card.innerText());
    const run = (await apiJson(base, 'GET', `v1/runs/${encodeURIComponent(runId)}`)).body;
    assert.deepEqual(run.config.scenario.constraints.keep_out, req.constraints.keep_out);
    await page.click('#runs-refresh');
    await page.waitForFunction((id) => {
      const tr = document.querySelector(`#runs-table tbody tr[data-run-id="${CSS.escape(id)}"]`);
      return tr && tr.querySelector('.collision');
    }, runId);
    const list = (await apiJson(base, 'GET', 'v1/runs?limit=10')).body.runs.find((r) => r.id === runId);
    for (const [agent, h] of Object.entries(list.headline)) {
      assert.equal(typeof h.collision_fraction, 'number', `${agent}: the headline carries the collision fraction`);
      close(Number(await page.getAttribute(`#runs-table tr[data-run-id="${runId}"] .headline div[data-agent="${agent}"] .collision`, 'data-value')), h.collision_fraction, `${agent} headline collisions`);
      close(Number(await page.getAttribute(`#runs-table tr[data-run-id="${runId}"] .headline div[data-agent="${agent}"] .final`, 'data-value')), h.final_distance_mean, `${agent} headline final distance`);
      close(h.collision_fraction, run.summary[agent].collision_fraction, `${agent} headline = summary`);
    }
    await card.getByRole('link', { name: 'Open' }).click();
    await page.waitForFunction(() => document.querySelectorAll('#run-summary-table td[data-metric="collision_fraction"]').length > 0);
    for (const [agent, stats] of Object.entries(run.summary)) {
      close(Number(await page.getAttribute(`#run-summary-table tr[data-agent="${agent}"] td[data-metric="collision_fraction"]`, 'data-value')), stats.collision_fraction, `${agent} collision fraction`);
    }
    await page.waitForFunction(() => (document.getElementById('run-plot').data || []).some((t) => t.meta && t.meta.kind === 'keep_out'));
    const runDisk = (await plotData('run-plot')).find((d) => d.meta && d.meta.kind === 'keep_out');
    close(Math.max(...runDisk.x), req.constraints.keep_out[0].center[0] + req.constraints.keep_out[0].radius, 'the run figure\'s disk');
    await shot('run-keep-out.png');
    assertClean('keep-out');
  });

  test('a sweep is made from a run\'s set-up over two axes, drawn against its grid, and deleted', { timeout: 500_000 }, async () => {
    phase = 'sweep';
    // Ten tiny sweeps first (one point each), so that the list has two pages.
    const tiny = [];
    for (let k = 1; k <= 10; k++) {
      const r = await apiJson(base, 'POST', 'v1/sweeps', {
        name: `tiny ${String(k).padStart(2, '0')}`, base: { preset: 'kouw2024', agents: ['EFE1'], repetitions: 1, scenario: { steps: 1 } }, grid: [{ path: '/seed', values: [k] }],
      });
      assert.equal(r.status, 202, JSON.stringify(r.body));
      tiny.push(r.body.id);
    }
    // A small run of the paper's preset, from the form.
    await page.click('#tab-runs');
    await page.locator('#run-form .field[data-path="/preset#choice"] select').selectOption('kouw2024');
    await page.getByLabel('Name', { exact: true }).fill('sweep base');
    await page.getByLabel('Repetitions per agent').fill('2');
    await page.getByLabel('Steps per trajectory').fill('3');
    await setRunAgents(['EFE1', 'EFE2']);
    // The form's own set-up can be a sweep's base too: its fields are offered.
    await page.click('#run-to-sweep');
    await page.waitForFunction(() => document.getElementById('sweep-base').value === 'form'
      && [...document.querySelectorAll('#sweep-paths option')].some((o) => o.value === '/scenario/steps'));
    const fromForm = await page.$$eval('#sweep-paths option', (os) => os.map((o) => o.value));
    const formRequest = JSON.parse(await page.evaluate(() => document.getElementById('run-raw').value));
    assert.ok(['/repetitions', '/seed', '/scenario/steps'].every((p) => fromForm.includes(p)), JSON.stringify(fromForm));
    assert.equal(formRequest.scenario.steps, 3);
    await page.click('#tab-runs');
    const runId = await submitRun();
    const card = page.locator(`.progress-card[data-run-id="${runId}"]`);
    await card.waitFor();
    await page.waitForFunction((id) => {
      const el = document.querySelector(`.progress-card[data-run-id="${CSS.escape(id)}"]`);
      return el && ['done', 'failed', 'cancelled'].includes(el.dataset.status);
    }, runId, { timeout: 300_000, polling: 200 });
    await card.getByRole('link', { name: 'Open' }).click();
    await page.waitForFunction(() => document.querySelectorAll('#run-summary-table tbody tr[data-agent]').length === 2);
    // Its page hands its normalised config to the Sweeps view.
    await page.click('#run-sweep');
    await page.waitForFunction(() => window.location.hash === '#sweeps');
    await page.waitForFunction(() => /^given$/.test(document.getElementById('sweep-base').value) && document.querySelectorAll('#sweep-paths option').length > 10);
    const run = (await apiJson(base, 'GET', `v1/runs/${encodeURIComponent(runId)}`)).body;
    const offered = await page.$$eval('#sweep-paths option', (os) => os.map((o) => o.value));
    assert.ok(offered.includes('/scenario/horizon') && offered.includes('/scenario/model/sensor/R/0/0'), JSON.stringify(offered.slice(0, 20)));
    assert.equal(offered.length, JSON.stringify(run.config).match(/-?\d+(\.\d+)?([eE][-+]?\d+)?(?=[,\]}])/g).length, 'every number of the config is offered');
    await page.getByLabel('Sweep name').fill('horizon and noise');
    await page.getByLabel('Field of axis 1').selectOption('/scenario/horizon');
    await page.getByLabel('Values of axis 1 (comma-separated)').fill('2, 0');
    await page.click('#sweep-add-axis');
    await page.getByLabel('Field of axis 2').selectOption('/scenario/model/sensor/R/0/0');
    await page.getByLabel('Values of axis 2 given as').selectOption('linspace');
    await page.getByLabel('From (axis 2)').fill('1e-6');
    await page.getByLabel('To (axis 2)').fill('1e-4');
    await page.getByLabel('Points (axis 2)').fill('2');
    assert.match(await page.innerText('#sweep-points'), /^4 grid points/);
    // A horizon of 0 makes no valid run: the server says so at that value, next to the axis.
    phase = 'sweep-422';
    await page.click('#sweep-submit');
    await page.waitForFunction(() => document.querySelector('.axis-card[data-axis="0"]').classList.contains('has-error'));
    assert.match(await page.innerText('.axis-card[data-axis="0"] .axis-error'), /\/grid\/0\/values\/1/);
    phase = 'sweep';
    await page.getByLabel('Values of axis 1 (comma-separated)').fill('2, 4');
    await page.click('#sweep-submit');
    await page.waitForFunction(() => /^#sweeps\/./.test(window.location.hash));
    const sweepId = decodeURIComponent((await page.evaluate(() => window.location.hash)).split('/')[1]);
    // Every point's run ends; the page follows.
    await page.waitForFunction(() => document.querySelectorAll('#sweep-table tbody tr').length === 4
      && [...document.querySelectorAll('#sweep-table tbody tr')].every((tr) => /done/.test(tr.innerText)), null, { timeout: 400_000, polling: 500 });
    const sweep = (await apiJson(base, 'GET', `v1/sweeps/${encodeURIComponent(sweepId)}`)).body;
    assert.deepEqual(sweep.grid.map((g) => g.path), ['/scenario/horizon', '/scenario/model/sensor/R/0/0']);
    assert.deepEqual(sweep.grid[1].values, [1e-6, 1e-4]);
    assert.equal(sweep.points.length, 4);
    await page.waitForFunction(() => (document.getElementById('sweep-plot').data || []).filter((t) => t.meta && t.meta.kind === 'sweep-heatmap').length === 2);
    // The table: per point its values, its run, and the metric the server summarised.
    for (const p of sweep.points) {
      const row = page.locator(`#sweep-table tbody tr[data-point="${p.index}"]`);
      assert.equal(await row.locator('td[data-axis="0"]').innerText(), String(p.values[0]));
      assert.equal(await row.getByRole('link').getAttribute('href'), `#runs/${p.run}`);
      for (const agent of ['EFE1', 'EFE2']) close(Number(await row.locator(`td[data-agent="${agent}"]`).getAttribute('data-value')), p.summary[agent].final_distance_mean, `point ${p.index} ${agent}`);
    }
    // The heat map of each agent holds the summaries at their grid cells.
    const heat = (await plotData('sweep-plot')).filter((t) => t.meta && t.meta.kind === 'sweep-heatmap');
    for (const t of heat) {
      for (const p of sweep.points) {
        const i = sweep.grid[0].values.indexOf(p.values[0]);
        const j = sweep.grid[1].values.indexOf(p.values[1]);
        close(t.z[j][i], p.summary[t.meta.agent].final_distance_mean, `heat map ${t.meta.agent} at ${p.values}`);
      }
    }
    await shot('sweep-heatmap.png');
    // Lines against the horizon, one per agent and noise level, with standard-error bars.
    await page.selectOption('#sweep-metric', 'min_station_distance_mean');
    await page.selectOption('#sweep-figure', 'lines:0');
    await page.waitForFunction(() => (document.getElementById('sweep-plot').data || []).filter((t) => t.meta && t.meta.kind === 'sweep-line').length === 4);
    for (const t of (await plotData('sweep-plot')).filter((d) => d.meta && d.meta.kind === 'sweep-line')) {
      const pts = sweep.points.filter((p) => p.values[1] === t.meta.others[0]).sort((a, b) => a.values[0] - b.values[0]);
      assert.deepEqual(t.x, pts.map((p) => p.values[0]));
      closeArrays(t.y, pts.map((p) => p.summary[t.meta.agent].min_station_distance_mean), `${t.name} line`);
      closeArrays(t.error_y.array, pts.map((p) => p.summary[t.meta.agent].min_station_distance_se), `${t.name} error bars`);
    }
    await shot('sweep.png');
    // Its runs side by side: the comparison names what the grid changed.
    await page.click('#sweep-compare');
    await page.waitForFunction(() => document.querySelectorAll('#compare-table tbody tr').length === 8);
    const changed = await page.$$eval('#compare-diff tbody tr', (trs) => trs.map((tr) => tr.dataset.path));
    assert.ok(changed.includes('/scenario/horizon') && changed.includes('/scenario/model/sensor/R/0/0'), JSON.stringify(changed));
    assert.ok(!changed.includes('/seed') && !changed.includes('/repetitions'), JSON.stringify(changed));
    await page.goBack();
    await page.waitForFunction(() => document.querySelectorAll('#sweep-table tbody tr').length === 4 && !document.getElementById('sweep-detail-view').hidden);
    // The list shows it; a run link opens the point's run.
    await page.click('#sweep-detail-view .back-link');
    await page.waitForFunction((id) => document.querySelector(`#sweeps-table tbody tr[data-sweep-id="${CSS.escape(id)}"]`), sweepId);
    assert.match(await page.innerText(`#sweeps-table tbody tr[data-sweep-id="${sweepId}"]`), /horizon and noise[\s\S]*\b4\b/);
    // Paged, newest first: ours and nine tiny ones, then the oldest tiny one.
    await page.waitForFunction(() => /page 1 of 2 \(11 sweeps\)/.test(document.getElementById('sweeps-page').textContent));
    assert.deepEqual(await page.$$eval('#sweeps-table tbody tr th a', (as) => as.map((a) => a.textContent)),
      ['horizon and noise', ...Array.from({ length: 9 }, (_, k) => `tiny ${String(10 - k).padStart(2, '0')}`)]);
    assert.equal(await page.isDisabled('#sweeps-prev'), true);
    await page.click('#sweeps-next');
    await page.waitForFunction(() => /page 2 of 2/.test(document.getElementById('sweeps-page').textContent));
    assert.deepEqual(await page.$$eval('#sweeps-table tbody tr th a', (as) => as.map((a) => a.textContent)), ['tiny 01']);
    assert.equal(await page.isDisabled('#sweeps-next'), true);
    await page.click('#sweeps-prev');
    await page.waitForFunction((id) => /page 1 of 2/.test(document.getElementById('sweeps-page').textContent)
      && document.querySelector(`#sweeps-table tbody tr[data-sweep-id="${CSS.escape(id)}"]`), sweepId);
    await page.click(`#sweeps-table tbody tr[data-sweep-id="${sweepId}"] a.button`);
    await page.waitForFunction(() => document.querySelectorAll('#sweep-table tbody tr').length === 4);
    // Delete with confirmation: the sweep and its runs go.
    await page.click('#sweep-delete');
    await page.locator('#confirm-dialog').waitFor({ state: 'visible' });
    assert.match(await page.innerText('#confirm-title'), /Delete sweep/);
    await page.click('#confirm-ok');
    await page.waitForFunction(() => window.location.hash === '#sweeps');
    assert.equal((await apiJson(base, 'GET', `v1/sweeps/${encodeURIComponent(sweepId)}`)).status, 404);
    for (const p of sweep.points) assert.equal((await apiJson(base, 'GET', `v1/runs/${encodeURIComponent(p.run)}`)).status, 404, `run ${p.run} removed`);
    await page.waitForFunction((id) => !document.querySelector(`#sweeps-table tbody tr[data-sweep-id="${CSS.escape(id)}"]`), sweepId);
    await apiJson(base, 'DELETE', `v1/runs/${encodeURIComponent(runId)}`);
    for (const id of tiny) assert.equal((await apiJson(base, 'DELETE', `v1/sweeps/${encodeURIComponent(id)}`)).status, 204);
    assertClean('sweep');
  });

  test('two runs ticked in the list are compared: summaries side by side, mean paths on one figure, config differences', { timeout: 400_000 }, async () => {
    phase = 'compare';
    const common = { preset: 'kouw2024', agents: ['EFE1', 'EFE2'], repetitions: 2 };
    const made = [];
    for (const [name, extra] of [['compare A', { seed: 1, scenario: { steps: 3, horizon: 3 } }],
      ['compare B', { seed: 2, scenario: { steps: 3, horizon: 5, constraints: { keep_out: [{ center: [0.5, 0], radius: 0.2 }], max_probability: 0.2 } } }]]) {
      const r = await apiJson(base, 'POST', 'v1/runs', { name, ...common, ...extra });
      assert.equal(r.status, 202, JSON.stringify(r.body));
      made.push(r.body.id);
    }
    const deadline = Date.now() + 300_000;
    for (const id of made) {
      for (;;) {
        const r = await apiJson(base, 'GET', `v1/runs/${encodeURIComponent(id)}`);
        if (['done', 'failed', 'cancelled'].includes(r.body.status)) { assert.equal(r.body.status, 'done'); break; }
        assert.ok(Date.now() < deadline, `run ${id} did not end`);
        await new Promise((res) => setTimeout(res, 200));
      }
    }
    const runs = await Promise.all(made.map(async (id) => (await apiJson(base, 'GET', `v1/runs/${encodeURIComponent(id)}`)).body));
    await page.goto(`${base}/#runs`);
    await page.waitForFunction((ids) => ids.every((id) => document.querySelector(`#runs-table tbody tr[data-run-id="${CSS.escape(id)}"]`)), made);
    assert.equal(await page.isDisabled('#runs-compare'), true);
    // The list's filters are the API's: an exact name, a status.
    await page.getByLabel('Name (exactly)').fill('compare B');
    await page.waitForFunction((id) => {
      const rows = document.querySelectorAll('#runs-table tbody tr');
      return rows.length === 1 && rows[0].dataset.runId === id;
    }, made[1]);
    assert.deepEqual((await apiJson(base, 'GET', 'v1/runs?name=compare%20B')).body.runs.map((r) => r.id), [made[1]]);
    await page.getByLabel('Name (exactly)').fill('');
    await page.selectOption('#runs-filter-status', 'running');
    await page.waitForFunction(() => document.querySelectorAll('#runs-table tbody tr').length === 0 && !document.getElementById('runs-empty').hidden);
    assert.match(await page.innerText('#runs-empty'), /matches the filters/);
    await page.selectOption('#runs-filter-status', 'done');
    await page.waitForFunction((ids) => ids.every((id) => document.querySelector(`#runs-table tbody tr[data-run-id="${CSS.escape(id)}"]`)), made);
    const doneTotal = (await apiJson(base, 'GET', 'v1/runs?status=done&limit=1')).body.total;
    assert.match(await page.innerText('#runs-page'), new RegExp(`\\(${doneTotal} runs\\)`));
    await page.selectOption('#runs-filter-status', '');
    await page.getByLabel(/^Compare run compare A/).check();
    assert.equal(await page.isDisabled('#runs-compare'), true, 'one run is no comparison');
    await page.getByLabel(/^Compare run compare B/).check();
    assert.equal(await page.innerText('#runs-compare'), 'Compare selected (2)');
    await page.click('#runs-compare');
    await page.waitForFunction(() => /^#runs\/compare\//.test(window.location.hash));
    await page.waitForFunction(() => document.querySelectorAll('#compare-table tbody tr').length === 4);
    for (const run of runs) {
      for (const [agent, stats] of Object.entries(run.summary)) {
        for (const metric of METRICS) {
          close(Number(await page.getAttribute(`#compare-table tr[data-agent="${agent}"][data-run="${run.id}"] td[data-metric="${metric}"]`, 'data-value')), stats[metric], `${run.name} ${agent} ${metric}`);
        }
      }
    }
    // Run B has keep-out disks: its collision fractions are in the table.
    for (const [agent, stats] of Object.entries(runs[1].summary)) {
      close(Number(await page.getAttribute(`#compare-table tr[data-agent="${agent}"][data-run="${runs[1].id}"] td[data-metric="collision_fraction"]`, 'data-value')), stats.collision_fraction, `${agent} collisions`);
    }
    const fig = await plotData('compare-plot');
    const means = fig.filter((d) => d.meta && d.meta.kind === 'compare-mean');
    assert.equal(means.length, 4);
    for (const t of means) {
      const run = runs.find((r) => r.id === t.meta.run);
      const tj = run.summary[t.meta.agent].trajectory;
      closeArrays(t.x, tj.true_mean.map((p) => p[0]), `${run.name} ${t.meta.agent} x1`);
      closeArrays(t.y, tj.true_mean.map((p) => p[1]), `${run.name} ${t.meta.agent} x2`);
      assert.equal(t.line.color, AGENT_COLORS[t.meta.agent]);
    }
    assert.equal(new Set(means.map((t) => t.line.dash)).size, 2, 'one line style per run');
    assert.ok(fig.some((d) => d.meta && d.meta.kind === 'keep_out' && d.meta.run === runs[1].id), 'run B\'s disk is drawn');
    assert.ok(fig.some((d) => d.meta && d.meta.kind === 'goal'), 'the goal is marked');
    // The differences: the name, the seed, the horizon and the disks; not the steps.
    const diff = await page.$$eval('#compare-diff tbody tr', (trs) => trs.map((tr) => [tr.dataset.path, ...[...tr.querySelectorAll('td')].map((td) => td.textContent)]));
    const byPath = Object.fromEntries(diff.map(([p, ...v]) => [p, v]));
    assert.deepEqual(byPath['/seed'], ['1', '2']);
    assert.deepEqual(byPath['/scenario/horizon'], ['3', '5']);
    assert.deepEqual(byPath['/name'], ['compare A', 'compare B']);
    assert.deepEqual(byPath['/scenario/constraints/keep_out/0/radius'], ['(absent)', '0.2']);
    assert.equal(byPath['/scenario/steps'], undefined);
    assert.equal(byPath['/scenario/model/sensor/R/0/0'], undefined);
    await shot('compare.png');
    for (const id of made) await apiJson(base, 'DELETE', `v1/runs/${encodeURIComponent(id)}`);
    assertClean('compare');
  });

  test('a running run is cancelled from its page and keeps the repetitions it finished', { timeout: 300_000 }, async () => {
    phase = 'cancel';
    const r = await apiJson(base, 'POST', 'v1/runs', { name: 'to cancel', preset: 'kouw2024', agents: ['EFE1'], repetitions: 400, seed: 3 });
    assert.equal(r.status, 202, JSON.stringify(r.body));
    const id = r.body.id;
    await page.goto(`${base}/#runs/${encodeURIComponent(id)}`);
    await page.locator('#run-cancel').waitFor({ state: 'visible' });
    // Some repetitions finish first.
    for (const deadline = Date.now() + 120_000; ;) {
      const run = (await apiJson(base, 'GET', `v1/runs/${encodeURIComponent(id)}`)).body;
      if (run.progress.completed >= 2) break;
      assert.ok(Date.now() < deadline && run.status !== 'done', `the run finished no repetition in time: ${JSON.stringify(run.progress)}`);
      await new Promise((res) => setTimeout(res, 100));
    }
    await page.click('#run-cancel');
    await page.waitForFunction(() => /cancelled after \d+ of \d+/.test(document.getElementById('run-detail-status').textContent));
    const run = (await apiJson(base, 'GET', `v1/runs/${encodeURIComponent(id)}`)).body;
    assert.equal(run.status, 'cancelled');
    assert.ok(run.progress.completed >= 2 && run.progress.completed < run.progress.total, JSON.stringify(run.progress));
    assert.equal(run.summary.EFE1.repetitions, run.progress.completed);
    assert.match(await page.innerText('#run-detail-status'), new RegExp(`after ${run.progress.completed} of ${run.progress.total}`));
    assert.equal(await page.isHidden('#run-cancel'), true);
    await page.waitForFunction(() => document.querySelector('#run-summary-table td[data-metric="final_distance_mean"]'));
    close(Number(await page.getAttribute('#run-summary-table tr[data-agent="EFE1"] td[data-metric="final_distance_mean"]', 'data-value')), run.summary.EFE1.final_distance_mean, 'the cancelled run\'s summary');
    assert.match(await page.innerText('#run-meta'), /cancelled/);
    await apiJson(base, 'DELETE', `v1/runs/${encodeURIComponent(id)}`);
    assertClean('cancel');
  });

  test('a 3-D set-up of the Runs form plots every position component, marks the goal, and its figures export as PNG, SVG and CSV', { timeout: 400_000 }, async () => {
    phase = '3d-run';
    await page.goto(`${base}/#runs`);
    await page.waitForFunction(() => document.body.dataset.ready === 'true');
    const form = page.locator('#run-form');
    await form.locator('.field[data-path="/preset#choice"] select').selectOption('custom');
    await form.locator('.field[data-path="/scenario/model/dynamics#choice"] select').selectOption('double_integrator_3d');
    await form.locator('.field[data-path="/scenario/model/sensor/type"] select').selectOption('range_bearing_elevation');
    await page.getByLabel('Name', { exact: true }).fill('3-D run');
    await page.getByLabel('Repetitions per agent').fill('2');
    await page.getByLabel('Steps per trajectory').fill('3');
    await setRunAgents(['EFE2']);
    const request = JSON.parse(await page.inputValue('#run-raw'));
    assert.equal(request.scenario.initial_state.length, 6);
    assert.equal(request.scenario.model.sensor.R.length, 3, 'R is 3 x 3 for range, azimuth, elevation');
    assert.equal(request.scenario.goal.cov.length, 3);
    const runId = await submitRun();
    const card = page.locator(`.progress-card[data-run-id="${runId}"]`);
    await card.waitFor();
    await page.waitForFunction((id) => {
      const el = document.querySelector(`.progress-card[data-run-id="${CSS.escape(id)}"]`);
      return el && ['done', 'failed', 'cancelled'].includes(el.dataset.status);
    }, runId, { timeout: 300_000, polling: 200 });
    assert.equal(await card.getAttribute('data-status'), 'done', await card.innerText());
    await card.getByRole('link', { name: 'Open' }).click();
    await page.waitForFunction(() => (document.getElementById('run-time-plot').data || []).some((t) => t.meta && t.meta.kind === 'time-mean' && t.meta.component === 2));
    const run = (await apiJson(base, 'GET', `v1/runs/${encodeURIComponent(runId)}`)).body;
    const tj = run.summary.EFE2.trajectory;
    const time = await plotData('run-time-plot');
    for (const c of [0, 1, 2]) {
      const t = time.find((d) => d.meta && d.meta.kind === 'time-mean' && d.meta.component === c);
      closeArrays(t.y, tj.true_mean.map((p) => p[c]), `x${c + 1} per step`);
    }
    await shot('run-3d.png');
    const titles = await page.evaluate(() => {
      const gd = document.getElementById('run-time-plot');
      return [gd._fullLayout.yaxis.title.text, gd._fullLayout.yaxis2.title.text, gd._fullLayout.yaxis3.title.text];
    });
    assert.deepEqual(titles, ['x1', 'x2', 'x3']);
    const fig = await plotData('run-plot');
    const goal = fig.find((d) => d.meta && d.meta.kind === 'goal');
    assert.deepEqual([goal.x[0], goal.y[0]], run.config.scenario.goal_position.slice(0, 2));
    // Exports from the mode bar: PNG and SVG made in the browser, the data as CSV; nothing that uploads.
    await page.hover('#run-time-plot');
    const buttons = await page.$$eval('#run-time-plot .modebar-btn', (bs) => bs.map((b) => b.getAttribute('data-title')));
    assert.ok(!buttons.some((t) => /cloud|chart studio|share|edit in/i.test(t || '')), JSON.stringify(buttons));
    const png = page.locator('#run-time-plot .modebar-btn[data-title="Download plot as a PNG"]');
    const [pngFile] = await Promise.all([page.waitForEvent('download'), png.click()]);
    assert.deepEqual([...readFileSync(await pngFile.path()).subarray(0, 4)], [0x89, 0x50, 0x4e, 0x47], 'a PNG file');
    const [svgFile] = await Promise.all([page.waitForEvent('download'), page.click('#run-time-plot .modebar-btn[data-title="Download as SVG"]')]);
    assert.match(readFileSync(await svgFile.path(), 'utf8').slice(0, 400), /<svg/);
    const [csvFile] = await Promise.all([page.waitForEvent('download'), page.click('#run-time-plot .modebar-btn[data-title="Download the data as CSV"]')]);
    const rows = readFileSync(await csvFile.path(), 'utf8').trim().split('\n').filter((l) => l.includes('time-mean'));
    assert.equal(rows.length, 3 * tj.true_mean.length, 'every component of every step');
    await apiJson(base, 'DELETE', `v1/runs/${encodeURIComponent(runId)}`);
    assertClean('3d-run');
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
