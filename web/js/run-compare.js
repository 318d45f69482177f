// Runs side by side (#runs/compare/<id>,<id>,...): their summaries in one
// table per agent and metric, their mean true paths on one figure (colour
// per agent, line style and marker per run, each run's stations, disks and
// goal), and the fields in which their normalised configs differ.

import { api, describeError } from './api.js';
import { AGENT_ORDER, agentColor, swatch } from './colors.js';
import { fmt } from './geometry.js';
import { axis, baseLayout, draw, purge } from './plots.js';
import { isFraction, runName, runScenario, shortId, summaryEntries, summaryMetrics } from './run-data.js';
import { scenarioMarkers, seriesFromSummary } from './run-figures.js';

const DASHES = ['solid', 'dash', 'dot', 'dashdot', 'longdash', 'longdashdot'];
const SYMBOLS = ['circle', 'square', 'diamond', 'triangle-up', 'cross', 'x'];
const $ = (id) => document.getElementById(id);
const escape = (k) => String(k).replace(/~/g, '~0').replace(/\//g, '~1');

// Every leaf of a JSON value as pointer -> value.
export function leaves(v, prefix = '', out = new Map()) {
  if (Array.isArray(v)) {
    if (v.length === 0) out.set(prefix, '[]');
    v.forEach((x, i) => leaves(x, `${prefix}/${i}`, out));
  } else if (v && typeof v === 'object') {
    if (Object.keys(v).length === 0) out.set(prefix, '{}');
    for (const [k, x] of Object.entries(v)) leaves(x, `${prefix}/${escape(k)}`, out);
  } else {
    out.set(prefix, v);
  }
  return out;
}

// The pointers at which the configs are not all equal, with each config's
// value there (undefined where a config has no such field), in the order
// they first appear.
export function configDifferences(configs) {
  const maps = configs.map((c) => leaves(c || {}));
  const keys = [];
  const seen = new Set();
  for (const m of maps) for (const k of m.keys()) if (!seen.has(k)) { seen.add(k); keys.push(k); }
  return keys
    .map((k) => ({ path: k, values: maps.map((m) => m.get(k)) }))
    .filter(({ values }) => values.some((v) => JSON.stringify(v) !== JSON.stringify(values[0])));
}

const agentOrder = (a, b) => {
  const ia = AGENT_ORDER.indexOf(a);
  const ib = AGENT_ORDER.indexOf(b);
  return (ia < 0 ? 99 : ia) - (ib < 0 ? 99 : ib) || a.localeCompare(b);
};

export class RunCompare {
  constructor({ caps }) {
    this.caps = caps;
    this.seq = 0;
  }

  async open(ids) {
    const seq = ++this.seq;
    $('compare-error').hidden = true;
    $('compare-title').textContent = `${ids.length} runs side by side`;
    for (const t of ['#compare-table', '#compare-diff']) { document.querySelector(`${t} thead`).textContent = ''; document.querySelector(`${t} tbody`).textContent = ''; }
    $('compare-same').hidden = true;
    purge($('compare-plot'));
    const status = $('compare-status');
    if (ids.length < 2) { status.textContent = 'Choose two or more runs in the list to compare them.'; return; }
    status.textContent = `Loading ${ids.length} runs…`;
    status.classList.add('busy');
    let runs;
    try {
      runs = await Promise.all(ids.map((id) => api('GET', `v1/runs/${encodeURIComponent(id)}`)));
    } catch (err) {
      if (seq !== this.seq) return;
      $('compare-error').textContent = err.status === 404 ? `A run is not there any more: ${describeError(err)}` : describeError(err);
      $('compare-error').hidden = false;
      status.textContent = '';
      status.classList.remove('busy');
      return;
    }
    if (seq !== this.seq) return;
    status.classList.remove('busy');
    const without = runs.filter((r) => !r.summary);
    status.textContent = without.length ? `No summary yet for ${without.map((r) => runName(r)).join(', ')} (${without.map((r) => r.status).join(', ')}).` : '';
    this.runs = runs;
    this.renderTable(runs);
    this.renderFigure(runs);
    this.renderDiff(runs);
  }

  label(run, k) { return `run ${k + 1}: ${runName(run)} (${shortId(run.id)})`; }

  renderTable(runs) {
    const perRun = runs.map((r) => summaryEntries(r.summary));
    const metrics = summaryMetrics(perRun.flat());
    const agents = [...new Set(perRun.flat().map((e) => e.name))].sort(agentOrder);
    const thead = document.querySelector('#compare-table thead');
    const tbody = document.querySelector('#compare-table tbody');
    const hr = document.createElement('tr');
    for (const [h, cls] of [['Agent', ''], ['Run', ''], ...metrics.map((m) => [m[1], 'num'])]) { const th = document.createElement('th'); th.scope = 'col'; th.textContent = h; if (cls) th.className = cls; hr.append(th); }
    thead.append(hr);
    for (const agent of agents) {
      const rows = runs.map((run, k) => ({ run, k, stats: (perRun[k].find((e) => e.name === agent) || {}).stats })).filter((x) => x.stats);
      rows.forEach(({ run, k, stats }, i) => {
        const tr = document.createElement('tr');
        tr.dataset.agent = agent;
        tr.dataset.run = run.id;
        if (i === 0) {
          const th = document.createElement('th');
          th.scope = 'rowgroup';
          th.rowSpan = rows.length;
          th.append(swatch(agent), ` ${agent}`);
          tr.append(th);
        }
        const rc = document.createElement('td');
        const a = document.createElement('a');
        a.href = `#runs/${encodeURIComponent(run.id)}`;
        a.textContent = `run ${k + 1}: ${runName(run)}`;
        a.title = `run ${run.id}`;
        rc.append(a);
        tr.append(rc);
        for (const [key] of metrics) {
          const td = document.createElement('td');
          td.className = 'num';
          td.dataset.metric = key;
          const v = stats[key];
          if (typeof v === 'number') td.dataset.value = String(v);
          const se = key.endsWith('_mean') ? stats[key.replace(/_mean$/, '_se')] : undefined;
          td.textContent = typeof v !== 'number' ? '—' : (isFraction(key) ? `${fmt(100 * v, 3)} %` : `${fmt(v)}${typeof se === 'number' ? ` ± ${fmt(se, 2)}` : ''}`);
          tr.append(td);
        }
        tbody.append(tr);
      });
    }
  }

  renderFigure(runs) {
    const traces = [];
    const markers = [];
    const seen = new Set();
    let labels = ['x1', 'x2'];
    runs.forEach((run, k) => {
      const sc = runScenario(run);
      const model = sc.model;
      const pos = this.caps.layout(model && model.dynamics).position;
      const names = this.caps.stateLabels(model && model.dynamics);
      if (k === 0) labels = [names[pos[0]], names[pos[1]]];
      const series = seriesFromSummary(summaryEntries(run.summary)) || [];
      for (const s of series) {
        traces.push({
          type: 'scatter', mode: 'lines+markers', name: `${s.name}, ${this.label(run, k)}`, legendgroup: `run-${k}`,
          x: s.trueMean.map((p) => p[0]), y: s.trueMean.map((p) => p[1]),
          line: { color: agentColor(s.name), width: 2.2, dash: DASHES[k % DASHES.length] },
          marker: { color: agentColor(s.name), size: 6, symbol: SYMBOLS[k % SYMBOLS.length] },
          hovertemplate: `${s.name}, run ${k + 1}: (%{x:.4g}, %{y:.4g})<extra></extra>`,
          meta: { kind: 'compare-mean', agent: s.name, run: run.id },
        });
      }
      // Stations, disks, start and goal: each one drawn once, named by the
      // run it first appears in when the runs differ there.
      const start = Array.isArray(sc.initial_state) ? [sc.initial_state[pos[0]], sc.initial_state[pos[1]]] : null;
      for (const m of scenarioMarkers(this.caps, sc, start)) {
        const key = JSON.stringify([m.meta && m.meta.kind, m.x, m.y]);
        if (seen.has(key)) continue;
        seen.add(key);
        markers.push({ ...m, name: k > 0 ? `${m.name} (run ${k + 1})` : m.name, meta: { ...m.meta, run: run.id } });
      }
    });
    draw($('compare-plot'), traces.concat(markers), baseLayout({
      title: { text: 'Mean true trajectories', x: 0.02, font: { size: 15 } },
      xaxis: axis(labels[0]),
      yaxis: axis(labels[1], { scaleanchor: 'x', scaleratio: 1 }),
      legend: { orientation: 'v', x: 1.01, y: 1, xanchor: 'left', font: { size: 11 } },
      margin: { l: 56, r: 8, t: 40, b: 48 },
    }));
  }

  renderDiff(runs) {
    const diffs = configDifferences(runs.map((r) => r.config));
    const thead = document.querySelector('#compare-diff thead');
    const tbody = document.querySelector('#compare-diff tbody');
    const hr = document.createElement('tr');
    for (const h of ['Field', ...runs.map((r, k) => this.label(r, k))]) { const th = document.createElement('th'); th.scope = 'col'; th.textContent = h; hr.append(th); }
    thead.append(hr);
    for (const d of diffs) {
      const tr = document.createElement('tr');
      tr.dataset.path = d.path;
      const th = document.createElement('th');
      th.scope = 'row';
      const code = document.createElement('code');
      code.textContent = d.path;
      th.append(code);
      tr.append(th);
      d.values.forEach((v, k) => {
        const td = document.createElement('td');
        td.className = 'diff-value';
        td.dataset.run = runs[k].id;
        td.textContent = v === undefined ? '(absent)' : (typeof v === 'string' ? v : JSON.stringify(v));
        tr.append(td);
      });
      tbody.append(tr);
    }
    $('compare-same').hidden = diffs.length > 0;
  }
}
