// The Runs view's list page: the stored runs (GET /v1/runs, newest first,
// paged, refreshed while one is running), the form that starts a run
// (POST /v1/runs) with every preset of the API or a set-up of your own, and
// a progress card per started run with the time left.

import { api, describeError } from './api.js';
import { swatch } from './colors.js';
import { RequestForm, getAt } from './forms.js';
import { fitDimensions, modelFields } from './model.js';
import { apiDefault } from './objective.js';
import { block, beliefGoalFields, boundsFields, placeInto, placementTargets } from './plan.js';
import { ellipsePoints } from './geometry.js';
import { goalPosition, stationsOf } from './model.js';
import { axis, baseLayout, draw, keepOutTraces, pointTrace, stationTrace } from './plots.js';
import { keepOutFields, keepOutTargets, placeKeepOut } from './keepout.js';
import { fmt } from './geometry.js';
import { Placer } from './scenario.js';
import { paperPlanRequest } from './presets.js';
import { Eta, TERMINAL, formatDate, progressOf, runAgents, runName, runReps, shortId } from './run-data.js';

const PAGE = 10;
const POLL_MS = 500;
export const CUSTOM = 'custom';

export const RUN_PATHS = {
  model: '/scenario/model', mean: '/scenario/belief/mean', cov: '/scenario/belief/cov',
  goal: '/scenario/goal', bounds: '/scenario/control_bounds', initial: '/scenario/initial_state',
};

// A set-up of your own starts from the paper's first step.
function customScenario() {
  const p = paperPlanRequest();
  return { model: p.model, initial_state: p.belief.mean.slice(), belief: p.belief, goal: p.goal, horizon: p.horizon, steps: 30, control_bounds: p.control_bounds };
}

export function agentTags(names) {
  return names.map((a) => {
    const w = document.createElement('span');
    w.className = 'agent-tag';
    w.append(swatch(a), ` ${a}`);
    return w;
  });
}

export function statusBadge(status) {
  const s = document.createElement('span');
  s.className = `badge badge-${status || 'unknown'}`;
  s.textContent = status || 'unknown';
  return s;
}

// A list item's summary headline: per agent the final distance to the goal
// and the closest approach to a station (mean ± standard error), and the
// collision fraction of a run with keep-out disks.
export function headlineNode(headline) {
  const box = document.createElement('div');
  box.className = 'headline';
  if (!headline || typeof headline !== 'object') { box.textContent = '—'; return box; }
  for (const [agent, h] of Object.entries(headline)) {
    if (!h || typeof h !== 'object') continue;
    const line = document.createElement('div');
    line.dataset.agent = agent;
    const pm = (m, se) => `${fmt(m, 3)}${typeof se === 'number' ? ` ± ${fmt(se, 2)}` : ''}`;
    line.title = `${agent}: final distance to the goal ${pm(h.final_distance_mean, h.final_distance_se)}, closest approach to a station ${pm(h.min_station_distance_mean, h.min_station_distance_se)}${typeof h.collision_fraction === 'number' ? `, ${fmt(100 * h.collision_fraction, 3)} % of the repetitions entered a keep-out disk` : ''}`;
    const final = document.createElement('span');
    final.className = 'final';
    final.dataset.value = String(h.final_distance_mean);
    // The means here; their standard errors in the tooltip.
    final.textContent = fmt(h.final_distance_mean, 3);
    const rest = document.createElement('span');
    rest.className = 'muted';
    rest.textContent = ` | ${fmt(h.min_station_distance_mean, 3)}`;
    line.append(swatch(agent), ` ${agent} `, final, rest);
    if (typeof h.collision_fraction === 'number') {
      const c = document.createElement('span');
      c.className = 'collision';
      c.dataset.value = String(h.collision_fraction);
      c.textContent = ` | ${fmt(100 * h.collision_fraction, 3)} % in a disk`;
      line.append(c);
    }
    box.append(line);
  }
  return box;
}

export class RunList {
  constructor({ caps, initial }) {
    this.caps = caps;
    this.tableBody = document.querySelector('#runs-table tbody');
    this.empty = document.getElementById('runs-empty');
    this.pageLabel = document.getElementById('runs-page');
    this.prev = document.getElementById('runs-prev');
    this.next = document.getElementById('runs-next');
    this.progressList = document.getElementById('run-progress-list');
    this.status = document.getElementById('run-status');
    this.offset = 0;
    this.total = null;
    this.active = false;
    this.tracked = new Map();   // run id -> progress card state
    this.details = new Map();   // run id -> its record, once it ended
    this.etas = new Map();      // run id -> its time-left estimate
    this.selected = new Map();  // run id -> name, chosen for comparison (kept across pages)
    this.compareButton = document.getElementById('runs-compare');

    const fit = (r) => { if (r.scenario && r.scenario.model && r.scenario.model.dynamics) fitDimensions(r, caps, RUN_PATHS); };
    const custom = (r) => r.preset === undefined;
    const inCustom = (f) => ({ ...f, when: (r) => custom(r) && (f.when ? f.when(r) : true) });
    const agentNames = caps.agents.map((a) => a.name);
    const warm = caps.schemas.RunScenario && caps.schemas.RunScenario.properties.warm_start;
    const fields = [
      { path: '/name', label: 'Name', kind: 'text', optional: true, placeholder: 'the preset\'s name' },
      {
        path: '/preset#choice', aliases: ['/preset'], label: 'Set-up', kind: 'select',
        options: [...caps.runPresets.map((p) => [p, `${p}: ${caps.runPresetDescription(p)}`]), [CUSTOM, 'your own set-up (below, or from the Plan view)']],
        get: (r) => r.preset ?? CUSTOM,
        set: (r, v) => {
          const keep = r.scenario ? { steps: r.scenario.steps, horizon: r.scenario.horizon } : {};
          if (v === CUSTOM) {
            delete r.preset;
            r.scenario = { ...customScenario(), ...Object.fromEntries(Object.entries(keep).filter(([, x]) => x !== undefined)) };
          } else {
            r.preset = v;
            r.scenario = Object.fromEntries(Object.entries(keep).filter(([, x]) => x !== undefined));
            if (Object.keys(r.scenario).length === 0) delete r.scenario;
          }
          if (!Array.isArray(r.agents) || r.agents.length === 0) r.agents = [agentNames[0]];
        },
      },
      {
        path: '/agents', label: 'Agents', kind: 'checkset', options: agentNames, swatch,
        // Agents given as objects (from the Plan view) stay unless unticked.
        set: (r, names) => {
          const old = Array.isArray(r.agents) ? r.agents : [];
          const objs = new Map(old.filter((a) => a && typeof a === 'object').map((a) => [a.name, a]));
          const others = old.filter((a) => a && typeof a === 'object' && !agentNames.includes(a.name));
          r.agents = [...others, ...names.map((n) => objs.get(n) || n)];
          if (r.agents.length === 0) delete r.agents;
        },
      },
      { path: '/repetitions', label: 'Repetitions per agent', kind: 'int', optional: true, placeholder: `default ${apiDefault(caps, 'RunRequest', 'repetitions', '')}` },
      { path: '/seed', label: 'Seed', kind: 'int', optional: true, placeholder: `default ${apiDefault(caps, 'RunRequest', 'seed', '')}` },
      { path: '/scenario/steps', label: 'Steps per trajectory', kind: 'int', optional: true, placeholder: 'from the preset' },
      { path: '/scenario/horizon', label: 'Planning horizon', kind: 'int', optional: true, placeholder: 'from the preset' },
      ...modelFields(caps, '/scenario/model', fit).map(inCustom),
      inCustom({ group: 'True start', path: '/scenario/initial_state', label: (r) => `x_0 of the true system (${caps.stateLabels(getAt(r, '/scenario/model/dynamics')).join(', ')})`, kind: 'vector' }),
      ...beliefGoalFields(caps, { model: '/scenario/model', mean: '/scenario/belief/mean', cov: '/scenario/belief/cov', goal: '/scenario/goal', beliefGroup: 'Initial belief' }).map(inCustom),
      ...boundsFields(caps, { model: '/scenario/model', bounds: '/scenario/control_bounds', group: 'Controls' }).map(inCustom),
      ...(warm ? [inCustom({ group: 'Controls', path: '/scenario/warm_start', label: 'Warm start of each step\'s plan', kind: 'select', optional: true, options: warm.enum, placeholder: `default ${warm.default}` })] : []),
      // Keep-out disks apply to a preset's scenario too (they override nothing).
      ...keepOutFields(caps, '/scenario/constraints', { group: 'Keep-out zones' }),
    ];
    this.form = new RequestForm({
      prefix: 'run',
      container: document.getElementById('run-fields'),
      raw: document.getElementById('run-raw'),
      rawError: document.getElementById('run-raw-error'),
      formError: document.getElementById('run-form-error'),
      fields,
      initial,
      onChange: () => { this.placer.fill(); this.renderScenario(); },
    });
    // The scenario editor of a set-up of your own, as in the Plan view.
    const at = { model: '/scenario/model', goal: '/scenario/goal' };
    this.placer = new Placer({
      plot: document.getElementById('run-scenario-plot'),
      select: document.getElementById('run-place'),
      targets: () => (custom(this.form.request) ? [...placementTargets(caps, this.form.request, at), ...keepOutTargets(caps, this.form.request, '/scenario/constraints')] : []),
      place: (id, p, { final }) => {
        const now = placeKeepOut(this.form.request, '/scenario/constraints', id, p) || placeInto(caps, this.form.request, id, p, { ...at, starts: ['/scenario/initial_state', '/scenario/belief/mean'], fit });
        this.form.refresh();
        if (final) this.form.onChange(this.form.request); else this.renderScenario();
        return now;
      },
      onMode: () => this.renderScenario(),
    });
    this.renderScenario();
    document.getElementById('run-form').addEventListener('submit', (ev) => { ev.preventDefault(); this.start(); });
    document.getElementById('runs-refresh').addEventListener('click', () => this.load());
    // Filters of GET /v1/runs: a status (the API's RunStatus values) and an exact name.
    this.filterStatus = document.getElementById('runs-filter-status');
    this.filterName = document.getElementById('runs-filter-name');
    const statuses = (caps.schemas.RunStatus && caps.schemas.RunStatus.enum) || [];
    for (const st of statuses) { const o = document.createElement('option'); o.value = st; o.textContent = st; this.filterStatus.append(o); }
    this.filterStatus.addEventListener('change', () => { this.offset = 0; this.load(); });
    this.filterName.addEventListener('input', () => {
      clearTimeout(this.filterTimer);
      this.filterTimer = setTimeout(() => { this.offset = 0; this.load(); }, 300);
    });
    this.prev.addEventListener('click', () => { this.offset = Math.max(0, this.offset - PAGE); this.load(); });
    this.next.addEventListener('click', () => { this.offset += PAGE; this.load(); });
  }

  stop() { clearTimeout(this.timer); }

  renderScenario() {
    const r = this.form.request;
    const fig = document.getElementById('run-scenario');
    fig.hidden = r.preset !== undefined || !r.scenario || !r.scenario.model;
    if (fig.hidden) return;
    const caps = this.caps;
    const sc = r.scenario;
    const layout = caps.layout(sc.model.dynamics);
    const pos = layout.position;
    const labels = caps.stateLabels(sc.model.dynamics);
    const traces = [];
    const stations = stationsOf(caps, sc.model);
    if (stations.length) traces.push(stationTrace(stations));
    traces.push(...keepOutTraces(sc.constraints));
    const x0 = Array.isArray(sc.initial_state) ? [sc.initial_state[pos[0]], sc.initial_state[pos[1]]] : null;
    if (x0) traces.push(pointTrace('start', 'true start', x0, 'circle-open'));
    const b = sc.belief || sc.initial_belief;
    try {
      if (b && Array.isArray(b.mean) && Array.isArray(b.cov)) {
        const e = ellipsePoints([b.mean[pos[0]], b.mean[pos[1]]], block(b.cov, pos));
        traces.push({ type: 'scatter', mode: 'lines', name: 'belief 1-sigma', x: e.x, y: e.y, line: { color: '#5f6670', dash: 'dash', width: 1.5 }, hoverinfo: 'skip', meta: { kind: 'belief-ellipse' } });
      }
    } catch { /* a covariance being typed */ }
    const g = goalPosition(caps, { goal: sc.goal, goal_position: sc.goal_position }, sc.model);
    if (g) traces.push(pointTrace('goal', 'goal', g, 'star'));
    const fixed = this.placer.axisRanges();
    draw(document.getElementById('run-scenario-plot'), traces, baseLayout({
      xaxis: axis(labels[pos[0]], fixed.x || {}),
      yaxis: axis(labels[pos[1]], { scaleanchor: 'x', scaleratio: 1, ...(fixed.y || {}) }),
      margin: { l: 44, r: 8, t: 8, b: 40 },
      showlegend: false,
      dragmode: this.placer.active() ? false : 'zoom',
    }));
  }

  async load() {
    clearTimeout(this.timer);
    // Only the newest request draws: an older answer (another page, or an
    // auto-refresh still on its way) is dropped.
    const seq = (this.seq = (this.seq || 0) + 1);
    try {
      const q = new URLSearchParams({ limit: String(PAGE), offset: String(this.offset) });
      if (this.filterStatus.value) q.set('status', this.filterStatus.value);
      if (this.filterName.value.trim()) q.set('name', this.filterName.value.trim());
      const d = await api('GET', `v1/runs?${q}`);
      if (seq !== this.seq) return;
      const runs = d.runs || [];
      this.total = typeof d.total === 'number' ? d.total : null;
      if (runs.length === 0 && this.offset > 0 && (this.total === null || this.offset >= this.total)) {
        this.offset = Math.max(0, this.offset - PAGE);
        if (this.total !== 0) { this.load(); return; }
      }
      this.render(runs);
      this.fillDetails(runs);
      if (this.active && runs.some((r) => !TERMINAL.has(r.status))) this.timer = setTimeout(() => this.load(), 2000);
    } catch (err) {
      if (seq === this.seq) this.status.textContent = `Could not list the runs: ${describeError(err)}`;
    }
  }

  // A list entry without agents or repetitions takes them from the run's record.
  async fillDetails(runs) {
    const need = runs.filter((r) => runAgents(r).length === 0 || runReps(r) === '');
    await Promise.all(need.map(async (r) => {
      let d = this.details.get(r.id);
      if (!d) {
        try { d = await api('GET', `v1/runs/${encodeURIComponent(r.id)}`); } catch { return; }
        if (TERMINAL.has(d.status)) this.details.set(r.id, d);
      }
      const tr = [...this.tableBody.querySelectorAll('tr')].find((row) => row.dataset.runId === String(r.id));
      if (!tr) return;
      const agentsCell = tr.querySelector('td.agents');
      if (agentsCell && agentsCell.childElementCount === 0) agentsCell.append(...agentTags(runAgents(d)));
      const repsCell = tr.querySelector('td.reps');
      if (repsCell && !repsCell.textContent) repsCell.textContent = String(runReps(d));
    }));
  }

  render(runs) {
    this.tableBody.textContent = '';
    this.empty.hidden = runs.length > 0 || this.offset > 0;
    this.empty.textContent = this.filterStatus.value || this.filterName.value.trim() ? 'No stored run matches the filters.' : 'No runs stored yet.';
    for (const run of runs) {
      const tr = document.createElement('tr');
      tr.dataset.runId = String(run.id);
      const pick = document.createElement('td');
      const box = document.createElement('input');
      box.type = 'checkbox';
      box.className = 'compare-pick';
      box.checked = this.selected.has(run.id);
      box.setAttribute('aria-label', `Compare run ${runName(run)} (${shortId(run.id)})`);
      box.addEventListener('change', () => {
        if (box.checked) this.selected.set(run.id, runName(run)); else this.selected.delete(run.id);
        this.updateCompare();
      });
      pick.append(box);
      tr.append(pick);
      const name = document.createElement('th');
      name.scope = 'row';
      const link = document.createElement('a');
      link.href = `#runs/${encodeURIComponent(run.id)}`;
      link.textContent = runName(run);
      name.append(link);
      const idSpan = document.createElement('span');
      idSpan.className = 'muted';
      idSpan.textContent = ` ${shortId(run.id)}`;
      idSpan.title = `run id ${run.id}`;
      name.append(idSpan);
      tr.append(name);
      const td = (content, cls) => {
        const c = document.createElement('td');
        if (content instanceof Node) c.append(content); else c.textContent = content;
        if (cls) c.className = cls;
        tr.append(c);
        return c;
      };
      // Date over time, so that the table fits beside the form.
      const [day, clock] = formatDate(run.created_at).split(' ');
      const created = td(day, 'created');
      if (clock) created.append(document.createElement('br'), clock);
      td(statusBadge(run.status));
      // The summary's headline per agent once there is one, else the agents' names.
      const agentsCell = td('', 'agents');
      if (run.headline && typeof run.headline === 'object' && Object.keys(run.headline).length) agentsCell.append(headlineNode(run.headline));
      else agentsCell.append(...agentTags(runAgents(run)));
      td(String(runReps(run)), 'num reps');
      const { completed, total } = progressOf(run);
      const prog = document.createElement('progress');
      prog.max = Math.max(1, total);
      prog.value = Math.min(completed, Math.max(1, total));
      prog.setAttribute('aria-label', `Progress of ${runName(run)}`);
      // A finished run needs no bar: its count says it.
      const cell = td(run.status === 'done' ? '' : prog, 'progress-cell');
      cell.append(`${run.status === 'done' ? '' : ' '}${completed}/${total}`);
      // Time left of a running run, from the progress of the list's refreshes.
      if (!this.etas.has(run.id)) this.etas.set(run.id, new Eta());
      const eta = this.etas.get(run.id);
      eta.add(completed, total, run.status);
      if (run.status === 'running') {
        const left = document.createElement('span');
        left.className = 'muted eta';
        left.textContent = ` ${eta.text()}`;
        cell.append(document.createElement('br'), left);
      }
      const open = document.createElement('a');
      open.href = `#runs/${encodeURIComponent(run.id)}`;
      open.className = 'button small';
      open.textContent = 'Open';
      open.setAttribute('aria-label', `Open run ${runName(run)}`);
      td(open, 'actions');
      this.tableBody.append(tr);
    }
    this.updateCompare();
    const page = Math.floor(this.offset / PAGE) + 1;
    const pages = this.total !== null ? Math.max(1, Math.ceil(this.total / PAGE)) : null;
    this.pageLabel.textContent = pages ? `page ${page} of ${pages} (${this.total} runs)` : `page ${page}`;
    this.prev.disabled = this.offset === 0;
    this.next.disabled = this.total !== null ? this.offset + PAGE >= this.total : runs.length < PAGE;
  }

  updateCompare() {
    const n = this.selected.size;
    this.compareButton.disabled = n < 2;
    this.compareButton.textContent = n ? `Compare selected (${n})` : 'Compare selected';
    this.compareButton.title = n < 2 ? 'Tick two or more runs to compare them' : [...this.selected.values()].join(', ');
  }

  compareHash() { return `#runs/compare/${[...this.selected.keys()].map(encodeURIComponent).join(',')}`; }

  async start() {
    const request = this.form.value();
    if (!request) return;
    this.form.clearErrors();
    const submit = document.getElementById('run-submit');
    submit.disabled = true;
    this.status.textContent = 'Submitting…';
    try {
      const d = await api('POST', 'v1/runs', request);
      this.status.textContent = `Run ${shortId(d.id)} started.`;
      this.track(d.id, request.name || request.preset || 'run');
      this.offset = 0;
      this.load();
    } catch (err) {
      this.status.textContent = 'The run was not started.';
      this.form.showApiError(err);
      if (!err.path) this.form.showFormError(describeError(err));
    } finally {
      submit.disabled = false;
    }
  }

  // A progress card for a started run, polled until the run ends: its
  // status as the server says it, repetitions done and the time left.
  track(id, name) {
    const card = document.createElement('div');
    card.className = 'progress-card';
    card.dataset.runId = String(id);
    const barId = `run-progress-${String(id).replace(/[^a-zA-Z0-9_-]/g, '_')}`;
    const label = document.createElement('label');
    label.htmlFor = barId;
    label.textContent = `${name} (${shortId(id)})`;
    label.title = `run id ${id}`;
    const bar = document.createElement('progress');
    bar.id = barId;
    bar.max = 1;
    bar.value = 0;
    const text = document.createElement('span');
    text.className = 'progress-text';
    text.textContent = 'submitted';
    const open = document.createElement('a');
    open.href = `#runs/${encodeURIComponent(id)}`;
    open.className = 'button small';
    open.textContent = 'Open';
    const close = document.createElement('button');
    close.type = 'button';
    close.className = 'small subtle';
    close.textContent = 'Dismiss';
    close.setAttribute('aria-label', `Dismiss the progress of run ${id}`);
    const entry = { card, bar, text, timer: null, errors: 0, stopped: false, eta: new Eta() };
    close.addEventListener('click', () => { clearTimeout(entry.timer); entry.stopped = true; card.remove(); this.tracked.delete(id); });
    card.append(label, bar, text, open, close);
    this.progressList.prepend(card);
    this.tracked.set(id, entry);
    const poll = async () => {
      if (entry.stopped) return;
      try {
        const run = await api('GET', `v1/runs/${encodeURIComponent(id)}`);
        entry.errors = 0;
        const { completed, total } = progressOf(run);
        entry.eta.add(completed, total, run.status);
        bar.max = Math.max(1, total);
        bar.value = Math.min(completed, bar.max);
        card.dataset.status = run.status;
        const why = run.error && run.status !== 'done' ? ` (${run.error})` : '';
        const left = run.status === 'running' ? `, ${entry.eta.text()}` : '';
        text.textContent = `${run.status}: ${completed} of ${total} repetitions${left}${why}`;
        if (TERMINAL.has(run.status)) {
          if (run.status === 'done') bar.value = bar.max;
          if (this.active) this.load();
          return;
        }
      } catch (err) {
        entry.errors += 1;
        if (err.status === 404) { text.textContent = 'deleted'; card.dataset.status = 'deleted'; return; }
        text.textContent = `could not read the progress: ${describeError(err)}`;
        if (entry.errors >= 10) return;
      }
      entry.timer = setTimeout(poll, POLL_MS);
    };
    poll();
  }

  forget(id) {
    const entry = this.tracked.get(id);
    if (entry) { entry.stopped = true; clearTimeout(entry.timer); entry.card.remove(); this.tracked.delete(id); }
    this.selected.delete(id);
  }
}
