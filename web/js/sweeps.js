// The Sweeps view: grids of runs over parameters of one base run (POST,
// GET and DELETE /v1/sweeps). The list page has the form that starts a sweep
// (a base set-up: the Runs form's, or a stored run's normalised config; one
// or more axes, each a JSON pointer chosen from the base's numeric fields
// with typed values or a linspace) and the stored sweeps, paged. A sweep's
// page shows per grid point its values, run, status and summary, and a
// chosen summary metric against the grid values: one line per agent with
// standard-error bars, or a heat map per agent for two axes.

import { api, describeError } from './api.js';
import { AGENT_ORDER, agentColor } from './colors.js';
import { loadCapabilities } from './capabilities.js';
import { parseVector } from './forms.js';
import { fmt } from './geometry.js';
import { axis, baseLayout, draw, purge } from './plots.js';
import { COLLISION, METRICS, TERMINAL, formatDate, isFraction, runName, shortId } from './run-data.js';
import { statusBadge } from './run-list.js';

const PAGE = 10;
const POLL_MS = 1000;
const $ = (id) => document.getElementById(id);

// ---- the base's numeric fields ----
const escape = (k) => String(k).replace(/~/g, '~0').replace(/\//g, '~1');

// Every number in a config as [pointer, value], in document order.
export function numericFields(config, prefix = '', out = []) {
  if (typeof config === 'number') { out.push([prefix, config]); return out; }
  if (Array.isArray(config)) config.forEach((v, i) => numericFields(v, `${prefix}/${i}`, out));
  else if (config && typeof config === 'object') for (const [k, v] of Object.entries(config)) numericFields(v, `${prefix}/${escape(k)}`, out);
  return out;
}

// n points from `from` to `to`, both included, rounded to 12 significant
// digits (0.1 + 0.2 is written 0.3).
export function linspace(from, to, n) {
  if (n === 1) return [from];
  return Array.from({ length: n }, (_, i) => Number((from + ((to - from) * i) / (n - 1)).toPrecision(12)));
}

// An axis' values, or a message saying what to fix.
export function axisValues(a) {
  if (a.mode === 'linspace') {
    const [from, to, n] = [Number(a.from), Number(a.to), Number(a.n)];
    if (String(a.from).trim() === '' || !Number.isFinite(from)) throw new Error('Enter the first value.');
    if (String(a.to).trim() === '' || !Number.isFinite(to)) throw new Error('Enter the last value.');
    if (!Number.isInteger(n) || n < 1) throw new Error('Enter how many points (a whole number, at least 1).');
    return linspace(from, to, n);
  }
  let v;
  try { v = parseVector(a.list || ''); } catch (e) { throw new Error(e.message); }
  if (v.length === 0) throw new Error('Enter at least one value.');
  return v;
}

// The short name of a pointer: its last parts (/scenario/model/sensor/R/0/0 -> R/0/0).
// (/scenario/constraints/keep_out/0/radius -> keep_out/0/radius).
export function shortPath(p) {
  const parts = String(p).split('/').filter(Boolean);
  const num = (x) => /^\d+$/.test(x);
  let i = parts.length - 1;
  while (i > 0 && num(parts[i])) i -= 1;
  if (i >= 2 && num(parts[i - 1])) i -= 2;
  return parts.slice(Math.max(0, i)).join('/');
}

// ---- the points' summaries ----
const NOT_METRICS = new Set(['name', 'repetitions', 'failed_trials', 'unusable_plans']);

export function sweepAgents(points) {
  const names = new Set();
  for (const p of points) for (const k of Object.keys(p.summary || {})) names.add(k);
  return [...names].sort((a, b) => {
    const ia = AGENT_ORDER.indexOf(a);
    const ib = AGENT_ORDER.indexOf(b);
    return (ia < 0 ? 99 : ia) - (ib < 0 ? 99 : ib) || a.localeCompare(b);
  });
}

export function sweepMetrics(points) {
  const keys = new Set();
  for (const p of points) for (const s of Object.values(p.summary || {})) for (const [k, v] of Object.entries(s || {})) if (typeof v === 'number' && !k.endsWith('_se') && !NOT_METRICS.has(k)) keys.add(k);
  const known = [...METRICS, COLLISION].filter(([k]) => keys.has(k));
  const rest = [...keys].filter((k) => !known.some(([m]) => m === k)).sort().map((k) => [k, k.replace(/_/g, ' ')]);
  return [...known, ...rest];
}

const seKey = (metric) => (metric.endsWith('_mean') ? metric.replace(/_mean$/, '_se') : null);
const valueOf = (p, agent, metric) => { const s = p.summary && p.summary[agent]; return s && typeof s[metric] === 'number' ? s[metric] : null; };
const seOf = (p, agent, metric) => { const k = seKey(metric); const s = p.summary && p.summary[agent]; return k && s && typeof s[k] === 'number' ? s[k] : null; };
// A grid value as written (1e-6, 0.25, 30).
const valueText = (v) => {
  if (typeof v !== 'number') return JSON.stringify(v);
  return v !== 0 && Math.abs(v) < 1e-3 ? Number(v.toPrecision(6)).toExponential() : String(Number(v.toPrecision(6)));
};

// Lines of `metric` against grid axis k: per agent, and per combination of
// the other axes' values.
export function sweepLines(sweep, metric, k) {
  const points = sweep.points || [];
  const grid = sweep.grid || [];
  const traces = [];
  const agents = sweepAgents(points);
  const combos = new Map();
  for (const p of points) {
    const key = JSON.stringify((p.values || []).filter((_, i) => i !== k));
    if (!combos.has(key)) combos.set(key, []);
    combos.get(key).push(p);
  }
  const dashes = ['solid', 'dash', 'dot', 'dashdot', 'longdash'];
  let c = 0;
  for (const [key, pts] of combos) {
    const others = JSON.parse(key);
    const label = others.length ? ` [${grid.filter((_, i) => i !== k).map((g, i) => `${shortPath(g.path)} = ${valueText(others[i])}`).join(', ')}]` : '';
    const sorted = [...pts].sort((a, b) => (typeof a.values[k] === 'number' && typeof b.values[k] === 'number' ? a.values[k] - b.values[k] : 0));
    for (const agent of agents) {
      const y = sorted.map((p) => valueOf(p, agent, metric));
      const se = sorted.map((p) => seOf(p, agent, metric));
      traces.push({
        type: 'scatter', mode: 'lines+markers', name: `${agent}${label}`,
        x: sorted.map((p) => p.values[k]), y, customdata: sorted.map((p) => p.run),
        error_y: { type: 'data', array: se.map((v) => v ?? 0), visible: se.some((v) => v !== null), color: agentColor(agent), thickness: 1.2, width: 4 },
        line: { color: agentColor(agent), width: 2, dash: dashes[c % dashes.length] }, marker: { size: 7, color: agentColor(agent) },
        hovertemplate: `${agent}${label}<br>${shortPath(grid[k].path)} = %{x}<br>%{y:.4g}<extra></extra>`,
        meta: { kind: 'sweep-line', agent, axis: k, others },
      });
    }
    c += 1;
  }
  return traces;
}

export class SweepsView {
  constructor({ navigate, runs }) {
    this.navigate = navigate;
    this.runs = runs;
    this.listView = $('sweeps-list-view');
    this.detailView = $('sweep-detail-view');
    this.status = $('sweep-status');
    this.offset = 0;
    this.total = null;
    this.axes = [];
    this.given = null;       // a base handed over: {request, label}
    this.baseFields = [];
    this.current = null;
    this.ready = loadCapabilities().then((caps) => this.setup(caps)).catch((err) => {
      this.status.textContent = `Could not load the server's capabilities: ${describeError(err)}`;
      throw err;
    });
  }

  setup(caps) {
    this.caps = caps;
    $('sweep-form').addEventListener('submit', (ev) => { ev.preventDefault(); this.start(); });
    $('sweep-add-axis').addEventListener('click', () => { this.addAxis(); });
    $('sweep-base').addEventListener('change', () => this.loadBaseFields());
    $('sweeps-refresh').addEventListener('click', () => this.load());
    $('sweeps-prev').addEventListener('click', () => { this.offset = Math.max(0, this.offset - PAGE); this.load(); });
    $('sweeps-next').addEventListener('click', () => { this.offset += PAGE; this.load(); });
    $('sweep-delete').addEventListener('click', () => this.confirmDelete());
    $('sweep-metric').addEventListener('change', () => this.renderDetail());
    $('sweep-figure').addEventListener('change', () => this.renderDetail());
    this.addAxis();
    if (this.pendingRoute) this.show(this.pendingRoute);
  }

  // ---- the form ----
  // A base set-up from elsewhere: the Runs form's request, or a stored run's config.
  useBase(request, label) {
    this.given = { request: structuredClone(request), label };
    this.baseChoice = 'given';
  }

  async fillBases() {
    const sel = $('sweep-base');
    const keep = this.baseChoice || sel.value || 'form';
    sel.textContent = '';
    const add = (value, text) => { const o = document.createElement('option'); o.value = value; o.textContent = text; sel.append(o); };
    if (this.given) add('given', this.given.label);
    add('form', 'the Runs form\'s set-up');
    try {
      const d = await api('GET', 'v1/runs?limit=20&offset=0');
      for (const r of d.runs || []) add(`run:${r.id}`, `stored run: ${runName(r)} (${shortId(r.id)})`);
    } catch (err) {
      $('sweep-base-help').textContent = `Could not list the stored runs: ${describeError(err)}`;
    }
    sel.value = [...sel.options].some((o) => o.value === keep) ? keep : 'form';
    this.baseChoice = null;
    await this.loadBaseFields();
  }

  // The base request of the chosen set-up.
  async baseRequest() {
    const v = $('sweep-base').value;
    if (v === 'given' && this.given) return this.given.request;
    if (v.startsWith('run:')) {
      const run = await api('GET', `v1/runs/${encodeURIComponent(v.slice(4))}`);
      return run.config;
    }
    return this.runs && this.runs.list ? structuredClone(this.runs.list.form.request) : {};
  }

  // The base's numeric fields become the path choices (with their values).
  async loadBaseFields() {
    const help = $('sweep-base-help');
    try {
      const base = await this.baseRequest();
      this.baseFields = numericFields(base);
      const list = $('sweep-paths');
      list.textContent = '';
      for (const [p, v] of this.baseFields) {
        const o = document.createElement('option');
        o.value = p;
        o.textContent = `${p} = ${v}`;
        list.append(o);
      }
      help.textContent = base.preset !== undefined && !base.scenario
        ? `A preset set-up lists only its own fields (${this.baseFields.length}); a stored run of it lists every field of its expanded config.`
        : `${this.baseFields.length} numeric fields: choose an axis' path from them (or type any pointer into the normalised config).`;
      for (const card of $('sweep-axes').querySelectorAll('.axis-card')) this.fillPathChoice(card);
    } catch (err) {
      help.textContent = `Could not read the base set-up: ${describeError(err)}`;
    }
  }

  fillPathChoice(card) {
    const sel = card.querySelector('select.axis-path-choice');
    const k = Number(card.dataset.axis);
    const a = this.axes[k];
    sel.textContent = '';
    const first = document.createElement('option');
    first.value = '';
    first.textContent = 'choose a numeric field…';
    sel.append(first);
    for (const [p, v] of this.baseFields) {
      const o = document.createElement('option');
      o.value = p;
      o.textContent = `${p} (now ${v})`;
      sel.append(o);
    }
    sel.value = this.baseFields.some(([p]) => p === a.path) ? a.path : '';
  }

  addAxis() {
    this.axes.push({ path: '', mode: 'list', list: '', from: '', to: '', n: '3' });
    this.renderAxes();
  }

  renderAxes() {
    const box = $('sweep-axes');
    box.textContent = '';
    this.axes.forEach((a, k) => {
      const card = document.createElement('fieldset');
      card.className = 'axis-card';
      card.dataset.axis = String(k);
      const legend = document.createElement('legend');
      legend.textContent = `Axis ${k + 1}`;
      card.append(legend);
      const field = (labelText, input, cls = '') => {
        const w = document.createElement('div');
        w.className = `field ${cls}`;
        const id = `sweep-axis-${k}-${labelText.replace(/[^a-z]+/gi, '-').toLowerCase()}`;
        const l = document.createElement('label');
        l.htmlFor = id;
        l.textContent = labelText;
        input.id = id;
        w.append(l, input);
        return w;
      };
      const text = (value, placeholder, on) => {
        const i = document.createElement('input');
        i.type = 'text';
        i.value = value;
        i.placeholder = placeholder;
        i.spellcheck = false;
        i.autocomplete = 'off';
        i.addEventListener('input', () => { on(i.value); this.updatePoints(); });
        return i;
      };
      const choice = document.createElement('select');
      choice.className = 'axis-path-choice';
      const path = text(a.path, '/scenario/horizon', (v) => { a.path = v; choice.value = this.baseFields.some(([p]) => p === v) ? v : ''; });
      path.setAttribute('list', 'sweep-paths');
      choice.addEventListener('change', () => { if (choice.value) { a.path = choice.value; path.value = choice.value; this.updatePoints(); } });
      card.append(field(`Field of axis ${k + 1}`, choice), field(`JSON pointer of axis ${k + 1}`, path));
      const mode = document.createElement('select');
      for (const [v, t] of [['list', 'typed values'], ['linspace', 'evenly spaced (linspace)']]) { const o = document.createElement('option'); o.value = v; o.textContent = t; mode.append(o); }
      mode.value = a.mode;
      mode.addEventListener('change', () => { a.mode = mode.value; this.renderAxes(); });
      card.append(field(`Values of axis ${k + 1} given as`, mode));
      if (a.mode === 'list') {
        card.append(field(`Values of axis ${k + 1} (comma-separated)`, text(a.list, 'e.g. 3, 5, 8', (v) => { a.list = v; })));
      } else {
        const row = document.createElement('div');
        row.className = 'row';
        row.append(field(`From (axis ${k + 1})`, text(a.from, 'first', (v) => { a.from = v; })),
          field(`To (axis ${k + 1})`, text(a.to, 'last', (v) => { a.to = v; })),
          field(`Points (axis ${k + 1})`, text(a.n, 'n', (v) => { a.n = v; })));
        card.append(row);
      }
      const msg = document.createElement('p');
      msg.className = 'field-error axis-error';
      msg.setAttribute('aria-live', 'polite');
      const values = document.createElement('p');
      values.className = 'field-help axis-values';
      card.append(values, msg);
      if (this.axes.length > 1) {
        const rm = document.createElement('button');
        rm.type = 'button';
        rm.className = 'small subtle';
        rm.textContent = `Remove axis ${k + 1}`;
        rm.addEventListener('click', () => { this.axes.splice(k, 1); this.renderAxes(); });
        card.append(rm);
      }
      box.append(card);
      this.fillPathChoice(card);
    });
    this.updatePoints();
  }

  // The grid's size, and each axis' values as they will be sent.
  updatePoints() {
    let n = 1;
    let ok = true;
    this.axes.forEach((a, k) => {
      const card = $('sweep-axes').querySelector(`.axis-card[data-axis="${k}"]`);
      if (!card) return;
      try {
        const v = axisValues(a);
        n *= v.length;
        card.querySelector('.axis-values').textContent = `${v.length} value${v.length === 1 ? '' : 's'}: ${v.map(valueText).join(', ')}`;
      } catch {
        ok = false;
        card.querySelector('.axis-values').textContent = '';
      }
    });
    $('sweep-points').textContent = ok ? `${n} grid point${n === 1 ? '' : 's'}, one run each.` : 'Every axis needs values.';
  }

  clearErrors() {
    $('sweep-form-error').hidden = true;
    for (const e of $('sweep-axes').querySelectorAll('.axis-error')) e.textContent = '';
    for (const c of $('sweep-axes').querySelectorAll('.axis-card')) c.classList.remove('has-error');
  }

  axisError(k, message) {
    const card = $('sweep-axes').querySelector(`.axis-card[data-axis="${k}"]`);
    if (!card) return false;
    card.classList.add('has-error');
    card.querySelector('.axis-error').textContent = message;
    card.scrollIntoView({ block: 'nearest' });
    return true;
  }

  formError(message) {
    const el = $('sweep-form-error');
    el.textContent = message;
    el.hidden = false;
  }

  async start() {
    this.clearErrors();
    const grid = [];
    for (const [k, a] of this.axes.entries()) {
      if (!a.path.trim().startsWith('/')) { this.axisError(k, 'Choose a field, or type a JSON pointer (it starts with /).'); this.formError('An axis has no field.'); return; }
      try {
        grid.push({ path: a.path.trim(), values: axisValues(a) });
      } catch (e) {
        this.axisError(k, e.message);
        this.formError('An axis\' values do not parse; see the message there.');
        return;
      }
    }
    const submit = $('sweep-submit');
    submit.disabled = true;
    this.status.textContent = 'Submitting…';
    try {
      const base = await this.baseRequest();
      const name = $('sweep-name').value.trim();
      const body = { base, grid };
      if (name) body.name = name;
      const d = await api('POST', 'v1/sweeps', body);
      this.status.textContent = `Sweep ${shortId(d.id)} started: ${d.points} runs.`;
      this.navigate(`#sweeps/${encodeURIComponent(d.id)}`);
    } catch (err) {
      this.status.textContent = 'The sweep was not started.';
      const m = /^\/grid\/(\d+)(\/|$)/.exec(err.path || '');
      const where = err.path ? ` (at ${err.path})` : '';
      if (m && this.axisError(Number(m[1]), `${err.message}${where}`)) this.formError(`The server rejected axis ${Number(m[1]) + 1}: ${err.message}${where}.`);
      else this.formError(describeError(err));
    } finally {
      submit.disabled = false;
    }
  }

  // ---- the list ----
  async load() {
    const seq = (this.seq = (this.seq || 0) + 1);
    try {
      const d = await api('GET', `v1/sweeps?limit=${PAGE}&offset=${this.offset}`);
      if (seq !== this.seq) return;
      this.total = typeof d.total === 'number' ? d.total : null;
      this.renderList(d.sweeps || []);
    } catch (err) {
      if (seq === this.seq) this.status.textContent = `Could not list the sweeps: ${describeError(err)}`;
    }
  }

  renderList(sweeps) {
    const body = document.querySelector('#sweeps-table tbody');
    body.textContent = '';
    $('sweeps-empty').hidden = sweeps.length > 0 || this.offset > 0;
    for (const s of sweeps) {
      const tr = document.createElement('tr');
      tr.dataset.sweepId = s.id;
      const th = document.createElement('th');
      th.scope = 'row';
      const a = document.createElement('a');
      a.href = `#sweeps/${encodeURIComponent(s.id)}`;
      a.textContent = s.name || '(untitled)';
      const id = document.createElement('span');
      id.className = 'muted';
      id.textContent = ` ${shortId(s.id)}`;
      th.append(a, id);
      tr.append(th);
      const td = (c, cls) => { const x = document.createElement('td'); if (c instanceof Node) x.append(c); else x.textContent = c; if (cls) x.className = cls; tr.append(x); };
      td(formatDate(s.created_at));
      td(String(s.points ?? (s.runs || []).length), 'num');
      td(`${(s.runs || []).length} runs`);
      const open = document.createElement('a');
      open.href = `#sweeps/${encodeURIComponent(s.id)}`;
      open.className = 'button small';
      open.textContent = 'Open';
      open.setAttribute('aria-label', `Open sweep ${s.name || s.id}`);
      td(open, 'actions');
      body.append(tr);
    }
    const page = Math.floor(this.offset / PAGE) + 1;
    const pages = this.total !== null ? Math.max(1, Math.ceil(this.total / PAGE)) : null;
    $('sweeps-page').textContent = pages ? `page ${page} of ${pages} (${this.total} sweeps)` : `page ${page}`;
    $('sweeps-prev').disabled = this.offset === 0;
    $('sweeps-next').disabled = this.total !== null ? this.offset + PAGE >= this.total : sweeps.length < PAGE;
  }

  // ---- one sweep ----
  async open(id) {
    this.close();
    const state = { id, sweep: null, timer: null };
    this.current = state;
    $('sweep-title').textContent = `Sweep ${shortId(id)}`;
    $('sweep-meta').textContent = '';
    $('sweep-detail-error').hidden = true;
    document.querySelector('#sweep-table thead').textContent = '';
    document.querySelector('#sweep-table tbody').textContent = '';
    purge($('sweep-plot'));
    $('sweep-detail-status').textContent = 'Loading…';
    await this.refresh(state);
  }

  close() {
    if (this.current) clearTimeout(this.current.timer);
    this.current = null;
  }

  async refresh(state) {
    if (this.current !== state) return;
    let sweep;
    try {
      sweep = await api('GET', `v1/sweeps/${encodeURIComponent(state.id)}`);
    } catch (err) {
      if (this.current !== state) return;
      $('sweep-detail-error').textContent = err.status === 404 ? `There is no sweep ${state.id} (it may have been deleted).` : describeError(err);
      $('sweep-detail-error').hidden = false;
      $('sweep-detail-status').textContent = '';
      return;
    }
    if (this.current !== state) return;
    const first = !state.sweep;
    state.sweep = sweep;
    if (first) this.fillFigureChoices(sweep);
    else this.fillMetrics(sweep);
    this.renderDetail();
    const points = sweep.points || [];
    const running = points.some((p) => !TERMINAL.has(p.status) && p.status !== 'deleted');
    $('sweep-detail-status').textContent = running ? 'Some runs are still going; the page updates as they finish.' : '';
    if (running) state.timer = setTimeout(() => this.refresh(state), POLL_MS);
  }

  fillMetrics(sweep) {
    const sel = $('sweep-metric');
    const keep = sel.value || 'final_distance_mean';
    const metrics = sweepMetrics(sweep.points || []);
    if (sel.options.length === metrics.length) return;
    sel.textContent = '';
    for (const [k, label] of metrics) { const o = document.createElement('option'); o.value = k; o.textContent = label; sel.append(o); }
    if (metrics.some(([k]) => k === keep)) sel.value = keep;
  }

  fillFigureChoices(sweep) {
    $('sweep-metric').textContent = '';
    this.fillMetrics(sweep);
    const sel = $('sweep-figure');
    sel.textContent = '';
    const grid = sweep.grid || [];
    if (grid.length >= 2) { const o = document.createElement('option'); o.value = 'heatmap'; o.textContent = `heat map: ${shortPath(grid[0].path)} × ${shortPath(grid[1].path)}`; sel.append(o); }
    grid.forEach((g, k) => { const o = document.createElement('option'); o.value = `lines:${k}`; o.textContent = `lines against ${shortPath(g.path)}`; sel.append(o); });
    sel.value = grid.length === 2 ? 'heatmap' : 'lines:0';
  }

  renderDetail() {
    const state = this.current;
    if (!state || !state.sweep) return;
    const sweep = state.sweep;
    const points = sweep.points || [];
    const grid = sweep.grid || [];
    $('sweep-title').textContent = sweep.name || `Sweep ${shortId(sweep.id)}`;
    // Every point's run side by side in the Runs view's comparison.
    const live = points.filter((p) => p.status !== 'deleted').map((p) => encodeURIComponent(p.run));
    $('sweep-compare').href = `#runs/compare/${live.join(',')}`;
    $('sweep-compare').hidden = live.length < 2;
    // What the sweep is.
    const meta = $('sweep-meta');
    meta.textContent = '';
    const add = (k, v) => { const dt = document.createElement('dt'); dt.textContent = k; const dd = document.createElement('dd'); dd.textContent = v; meta.append(dt, dd); };
    add('Id', sweep.id);
    add('Created', formatDate(sweep.created_at));
    const b = sweep.base || {};
    if (b.preset) add('Preset', b.preset);
    if (Array.isArray(b.agents)) add('Agents', b.agents.map((a) => (typeof a === 'string' ? a : a.name)).join(', '));
    if (b.repetitions !== undefined) add('Repetitions per run', String(b.repetitions));
    grid.forEach((g, k) => add(`Axis ${k + 1}`, `${g.path} = ${(g.values || []).map(valueText).join(', ')}`));
    // Progress over the points' runs.
    const counts = sweep.status_counts || {};
    const done = points.filter((p) => TERMINAL.has(p.status)).length;
    $('sweep-progress').hidden = false;
    $('sweep-progress-bar').max = Math.max(1, points.length);
    $('sweep-progress-bar').value = done;
    $('sweep-progress-text').textContent = `${done} of ${points.length} runs ended (${Object.entries(counts).map(([k, v]) => `${v} ${k}`).join(', ')})`;
    const metric = $('sweep-metric').value || 'final_distance_mean';
    const label = ([...METRICS, COLLISION].find(([k]) => k === metric) || [metric, metric.replace(/_/g, ' ')])[1];
    this.renderFigure(sweep, metric, label);
    this.renderTable(sweep, metric, label);
  }

  renderFigure(sweep, metric, label) {
    const el = $('sweep-plot');
    const points = sweep.points || [];
    const grid = sweep.grid || [];
    const fig = $('sweep-figure').value || 'lines:0';
    const agents = sweepAgents(points);
    const ylabel = isFraction(metric) ? `${label} (fraction)` : label;
    if (fig === 'heatmap' && grid.length >= 2) {
      const xs = grid[0].values.map(valueText);
      const ys = grid[1].values.map(valueText);
      const at = (p, k) => grid[k].values.findIndex((v) => JSON.stringify(v) === JSON.stringify(p.values[k]));
      const traces = [];
      const layout = baseLayout({ margin: { l: 84, r: 16, t: 48, b: 56 }, annotations: [], coloraxis: { colorscale: 'Viridis', colorbar: { title: { text: label, side: 'right' } } } });
      const n = Math.max(1, agents.length);
      const gap = 0.1;
      const w = (1 - gap * (n - 1)) / n;
      agents.forEach((agent, i) => {
        const z = ys.map(() => xs.map(() => null));
        for (const p of points) {
          // With more than two axes the heat map shows the first value of the others.
          if (grid.slice(2).some((g, j) => JSON.stringify(p.values[j + 2]) !== JSON.stringify(g.values[0]))) continue;
          const xi = at(p, 0);
          const yi = at(p, 1);
          if (xi >= 0 && yi >= 0) z[yi][xi] = valueOf(p, agent, metric);
        }
        const sx = i === 0 ? '' : String(i + 1);
        traces.push({
          type: 'heatmap', x: xs, y: ys, z, coloraxis: 'coloraxis', xaxis: `x${sx}`, yaxis: `y${sx}`, name: agent,
          texttemplate: '%{z:.3g}', hovertemplate: `${agent}<br>${shortPath(grid[0].path)} = %{x}<br>${shortPath(grid[1].path)} = %{y}<br>${label} %{z:.4g}<extra></extra>`,
          meta: { kind: 'sweep-heatmap', agent },
        });
        layout[`xaxis${sx}`] = axis(shortPath(grid[0].path), { type: 'category', domain: [i * (w + gap), i * (w + gap) + w], anchor: `y${sx}` });
        layout[`yaxis${sx}`] = axis(i === 0 ? shortPath(grid[1].path) : '', { type: 'category', anchor: `x${sx}`, ...(i ? { showticklabels: true } : {}) });
        layout.annotations.push({ text: `<b>${agent}</b>`, xref: 'paper', yref: 'paper', x: i * (w + gap) + w / 2, y: 1.02, xanchor: 'center', yanchor: 'bottom', showarrow: false, font: { color: agentColor(agent) } });
      });
      layout.title = { text: `${label} per grid point`, x: 0.02, font: { size: 15 } };
      layout.margin.t = 60;
      draw(el, traces, layout);
      $('sweep-caption').textContent = `x: ${grid[0].path}, y: ${grid[1].path}; each cell is the mean over the point's repetitions.${grid.length > 2 ? ' The other axes are at their first value.' : ''}`;
      return;
    }
    const k = Number(fig.split(':')[1]) || 0;
    const traces = sweepLines(sweep, metric, k);
    const xv = (grid[k] && grid[k].values) || [];
    const numeric = xv.every((v) => typeof v === 'number');
    const positive = numeric && xv.every((v) => v > 0);
    const logX = positive && xv.length > 1 && Math.max(...xv) / Math.min(...xv) >= 100;
    draw(el, traces, baseLayout({
      title: { text: `${label} against ${shortPath(grid[k] ? grid[k].path : '')}`, x: 0.02, font: { size: 15 } },
      xaxis: axis(grid[k] ? grid[k].path : '', numeric ? { type: logX ? 'log' : 'linear' } : { type: 'category' }),
      yaxis: axis(ylabel),
      legend: { orientation: 'v', x: 1.01, y: 1, xanchor: 'left', font: { size: 12 } },
      margin: { l: 64, r: 8, t: 40, b: 52 },
    }));
    $('sweep-caption').textContent = `One line per agent${grid.length > 1 ? ' and combination of the other axes' : ''}; bars are ±1 standard error where the summary has one.${logX ? ' Logarithmic x axis.' : ''}`;
  }

  renderTable(sweep, metric, label) {
    const points = sweep.points || [];
    const grid = sweep.grid || [];
    const agents = sweepAgents(points);
    const thead = document.querySelector('#sweep-table thead');
    const tbody = document.querySelector('#sweep-table tbody');
    thead.textContent = '';
    tbody.textContent = '';
    const hr = document.createElement('tr');
    const heads = [['#', 'num'], ...grid.map((g) => [g.path, 'num']), ['Status', ''], ['Progress', ''], ['Run', ''], ...agents.map((a) => [`${a}: ${label}`, 'num'])];
    for (const [h, cls] of heads) { const th = document.createElement('th'); th.scope = 'col'; th.textContent = h; if (cls) th.className = cls; hr.append(th); }
    thead.append(hr);
    for (const p of points) {
      const tr = document.createElement('tr');
      tr.dataset.point = String(p.index);
      const td = (c, cls) => { const x = document.createElement('td'); if (c instanceof Node) x.append(c); else x.textContent = c; if (cls) x.className = cls; tr.append(x); return x; };
      td(String(p.index + 1), 'num');
      (p.values || []).forEach((v, k) => { const c = td(valueText(v), 'num'); c.dataset.axis = String(k); });
      td(statusBadge(p.status));
      const prog = p.progress || { completed: 0, total: 0 };
      td(`${prog.completed}/${prog.total}`, 'num');
      if (p.status === 'deleted') td('—');
      else {
        const a = document.createElement('a');
        a.href = `#runs/${encodeURIComponent(p.run)}`;
        a.textContent = shortId(p.run);
        a.title = `run ${p.run}`;
        td(a);
      }
      for (const agent of agents) {
        const v = valueOf(p, agent, metric);
        const se = seOf(p, agent, metric);
        const c = td(v === null ? '—' : (isFraction(metric) ? `${fmt(100 * v, 3)} %` : `${fmt(v, 4)}${se !== null ? ` ± ${fmt(se, 2)}` : ''}`), 'num');
        c.dataset.agent = agent;
        if (v !== null) c.dataset.value = String(v);
      }
      tbody.append(tr);
    }
  }

  confirmDelete() {
    const state = this.current;
    if (!state) return;
    const dialog = $('confirm-dialog');
    const name = state.sweep ? state.sweep.name : state.id;
    const n = state.sweep ? (state.sweep.points || []).length : 0;
    $('confirm-title').textContent = 'Delete sweep?';
    $('confirm-text').textContent = `Delete the sweep "${name}" (${state.id}) and its ${n} runs with their stored trajectories? Running runs are cancelled. This cannot be undone.`;
    const onClose = async () => {
      dialog.removeEventListener('close', onClose);
      if (dialog.returnValue !== 'confirm' || this.current !== state) return;
      try {
        await api('DELETE', `v1/sweeps/${encodeURIComponent(state.id)}`);
        this.status.textContent = `Sweep ${shortId(state.id)} deleted.`;
        this.navigate('#sweeps');
      } catch (err) {
        $('sweep-detail-error').textContent = `Could not delete the sweep: ${describeError(err)}`;
        $('sweep-detail-error').hidden = false;
      }
    };
    dialog.returnValue = '';
    dialog.addEventListener('close', onClose);
    dialog.showModal();
  }

  // ---- routing ----
  show(route) {
    if (!this.caps) { this.pendingRoute = route || {}; return; }
    if (route && route.sweepId) {
      this.listView.hidden = true;
      this.detailView.hidden = false;
      this.open(route.sweepId);
    } else {
      this.close();
      this.detailView.hidden = true;
      this.listView.hidden = false;
      this.fillBases();
      this.load();
    }
  }

  hide() { this.close(); }
}
