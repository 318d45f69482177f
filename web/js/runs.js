// The Runs view: closed-loop Monte Carlo experiments stored by the server.
// The list (GET /v1/runs, newest first, paged), a form that starts a run
// (POST /v1/runs) with a progress bar fed by GET /v1/runs/{id}, and a run
// page with the paper's Figure 3 (mean true trajectory per agent with a
// standard-error ribbon, and the mean estimate), individual repetitions on
// demand, the summary table, downloads and deletion.

import { api, describeError } from './api.js';
import { agentColor, swatch, withAlpha } from './colors.js';
import { RequestForm } from './forms.js';
import { fmt, meanAndSe, ribbonPolygon } from './geometry.js';
import { goalPosition, stationsOf } from './model.js';
import { axis, baseLayout, draw, keepOutTraces, pointTrace, purge, resizeWithin, stationTrace } from './plots.js';
import { paperRunRequest } from './presets.js';

const PAGE = 10;
const POLL_MS = 500;
const TERMINAL = new Set(['done', 'failed', 'cancelled']);

// The summary metrics of the contract, in the order of the table.
export const METRICS = [
  ['final_distance_mean', 'Final distance to goal'],
  ['min_station_distance_mean', 'Closest approach to a station'],
  ['estimation_error_mean', 'Estimation error'],
  ['lost_fraction', 'Lost fraction'],
  ['plan_ms_median', 'Planning time, median (ms)'],
];
// Per-step arrays of the summary that carry Figure 3 (when the server sends them).
const SERIES_KEYS = {
  trueMean: ['true_mean', 'mean_true', 'true_states_mean'],
  trueSe: ['true_se', 'se_true', 'true_states_se'],
  estMean: ['estimate_mean', 'mean_estimate', 'estimates_mean'],
  estSe: ['estimate_se', 'se_estimate', 'estimates_se'],
};

const FIELDS = [
  { path: '/name', label: 'Name', kind: 'text', optional: true, placeholder: 'untitled' },
  { path: '/preset', label: 'Scenario preset', kind: 'select', options: [['kouw2024', 'kouw2024: the paper\'s experiment (Section 5)']] },
  { path: '/agents', label: 'Agents', kind: 'checkset', options: ['EFE1', 'EFE2', 'EFER', 'EFEU', 'MPC'], swatch },
  { path: '/repetitions', label: 'Repetitions per agent', kind: 'int' },
  { path: '/seed', label: 'Seed', kind: 'int' },
  { path: '/scenario/steps', label: 'Steps per trajectory', kind: 'int', optional: true, placeholder: 'from the preset (30)' },
  { path: '/scenario/horizon', label: 'Planning horizon', kind: 'int', optional: true, placeholder: 'from the preset (5)' },
];

// ---- tolerant readers of the server's shapes ----
const listOf = (d, keys) => {
  if (Array.isArray(d)) return d;
  for (const k of keys) if (d && Array.isArray(d[k])) return d[k];
  return [];
};
const nameOf = (a) => (typeof a === 'string' ? a : (a && (a.name || a.agent)) || '?');
export const runAgents = (run) => listOf(run.agents || (run.config && run.config.agents) || (run.request && run.request.agents), []).map(nameOf);
const runCreated = (run) => run.created_at || run.created || run.createdAt || run.submitted_at || '';
const runReps = (run) => run.repetitions ?? (run.config && run.config.repetitions) ?? '';
// Run ids are long hashes: show a prefix, keep the whole id in a tooltip.
const shortId = (id) => { const t = String(id); return t.length > 10 ? `${t.slice(0, 8)}…` : t; };
const runName = (run) => run.name || (run.config && run.config.name) || '(untitled)';
function progressOf(run) {
  const p = run.progress || {};
  const completed = Number(p.completed ?? run.completed ?? 0);
  const total = Number(p.total ?? run.total ?? 0);
  return { completed, total };
}

// [{name, stats}] from a summary keyed by agent, or a list of per-agent objects.
export function summaryEntries(summary) {
  if (!summary) return [];
  const list = Array.isArray(summary) ? summary : (Array.isArray(summary.agents) ? summary.agents : null);
  if (list) return list.map((s) => ({ name: nameOf(s), stats: s }));
  return Object.entries(summary).filter(([, v]) => v && typeof v === 'object' && !Array.isArray(v)).map(([name, stats]) => ({ name, stats }));
}

// A per-step series of a summary, at its top level or in its "trajectory" object.
const pick = (stats, keys) => {
  for (const obj of [stats, stats.trajectory, stats.trajectories, stats.figure3]) {
    if (!obj || typeof obj !== 'object') continue;
    for (const k of keys) if (Array.isArray(obj[k]) && obj[k].length) return obj[k];
  }
  return null;
};
const pos = (row) => (Array.isArray(row) ? [row[0], row[1]] : [row.mean[0], row.mean[1]]);
// Standard errors may be null where they are undefined (a single repetition).
const sePos = (row) => pos(row).map((v) => (typeof v === 'number' && Number.isFinite(v) ? v : 0));

// Every page of a trajectories query: the server answers a page at a time
// and names the next one's offset (null on the last page).
async function allPages(path) {
  const out = [];
  let offset = 0;
  for (let pages = 0; pages < 10000; pages += 1) {
    const d = await api('GET', `${path}&limit=200&offset=${offset}`);
    out.push(...trajectoriesOf(d));
    if (!d || typeof d.next_offset !== 'number' || d.next_offset <= offset) break;
    offset = d.next_offset;
  }
  return out;
}

// Flat [{agent, rep, trial}] from the trajectories endpoint.
export function trajectoriesOf(d) {
  const out = [];
  const add = (item, agent, rep) => {
    const trial = item.trial && typeof item.trial === 'object' ? item.trial : item;
    out.push({ agent: item.agent || item.name || agent, rep: item.rep ?? item.repetition ?? item.index ?? rep, trial });
  };
  const src = d && !Array.isArray(d) && d.trajectories !== undefined ? d.trajectories : d;
  if (Array.isArray(src)) {
    src.forEach((item, i) => {
      if (Array.isArray(item.repetitions) || Array.isArray(item.trials)) (item.repetitions || item.trials).forEach((t, r) => add(t, nameOf(item), r));
      else add(item, '?', i);
    });
  } else if (src && typeof src === 'object') {
    for (const [agent, reps] of Object.entries(src)) if (Array.isArray(reps)) reps.forEach((t, r) => add(t, agent, r));
  }
  return out;
}

function download(filename, text, type) {
  const blob = new Blob([text], { type });
  const url = URL.createObjectURL(blob);
  const a = document.createElement('a');
  a.href = url;
  a.download = filename;
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(url), 1000);
}

const csvCell = (v) => {
  if (v === null || v === undefined) return '';
  const s = typeof v === 'number' ? String(v) : String(v);
  return /[",\n]/.test(s) ? `"${s.replace(/"/g, '""')}"` : s;
};
const csvLine = (cells) => cells.map(csvCell).join(',');

function formatDate(s) {
  if (!s) return '—';
  const d = new Date(typeof s === 'number' ? (s < 1e12 ? s * 1000 : s) : s);
  if (Number.isNaN(d.getTime())) return String(s);
  // Local time, compact: 2024-05-01 14:03:59.
  const two = (n) => String(n).padStart(2, '0');
  return `${d.getFullYear()}-${two(d.getMonth() + 1)}-${two(d.getDate())} ${two(d.getHours())}:${two(d.getMinutes())}:${two(d.getSeconds())}`;
}

function agentTags(names) {
  return names.map((a) => {
    const w = document.createElement('span');
    w.className = 'agent-tag';
    w.append(swatch(a), ` ${a}`);
    return w;
  });
}

function statusBadge(status) {
  const s = document.createElement('span');
  s.className = `badge badge-${status || 'unknown'}`;
  s.textContent = status || 'unknown';
  return s;
}

export class RunsView {
  constructor({ navigate }) {
    this.navigate = navigate;
    this.listView = document.getElementById('runs-list-view');
    this.detailView = document.getElementById('run-detail-view');
    this.tableBody = document.querySelector('#runs-table tbody');
    this.empty = document.getElementById('runs-empty');
    this.pageLabel = document.getElementById('runs-page');
    this.prev = document.getElementById('runs-prev');
    this.next = document.getElementById('runs-next');
    this.progressList = document.getElementById('run-progress-list');
    this.offset = 0;
    this.total = null;
    this.active = false;
    this.tracked = new Map();   // run id -> progress card state
    this.current = null;        // the open run page
    this.trajCache = new Map(); // run id -> Promise of [{agent, rep, trial}]

    this.form = new RequestForm({
      prefix: 'run',
      container: document.getElementById('run-fields'),
      raw: document.getElementById('run-raw'),
      rawError: document.getElementById('run-raw-error'),
      formError: document.getElementById('run-form-error'),
      fields: FIELDS,
      initial: paperRunRequest(),
    });
    document.getElementById('run-form').addEventListener('submit', (ev) => { ev.preventDefault(); this.start(); });
    document.getElementById('runs-refresh').addEventListener('click', () => this.loadList());
    this.prev.addEventListener('click', () => { this.offset = Math.max(0, this.offset - PAGE); this.loadList(); });
    this.next.addEventListener('click', () => { this.offset += PAGE; this.loadList(); });
    document.getElementById('run-delete').addEventListener('click', () => this.confirmDelete());
    document.getElementById('run-download-json').addEventListener('click', () => this.downloadJson());
    document.getElementById('run-download-csv').addEventListener('click', () => this.downloadTrajectoriesCsv());
    document.getElementById('run-download-summary-csv').addEventListener('click', () => this.downloadSummaryCsv());
    this.showReps = document.getElementById('run-show-reps');
    this.repSelect = document.getElementById('run-rep-select');
    this.showReps.addEventListener('change', () => { this.repSelect.disabled = !this.showReps.checked; this.renderFigures(); });
    this.repSelect.addEventListener('change', () => this.renderFigures());
  }

  // ---- routing ----
  show(route) {
    this.active = true;
    if (route && route.runId) this.openRun(route.runId);
    else this.showList();
  }

  hide() {
    this.active = false;
    clearTimeout(this.listTimer);
  }

  showList() {
    this.closeRun();
    this.detailView.hidden = true;
    this.listView.hidden = false;
    this.loadList();
    resizeWithin(this.listView);
  }

  // ---- the list ----
  async loadList() {
    clearTimeout(this.listTimer);
    const status = document.getElementById('run-status');
    // Only the newest request draws: an older answer (another page, or an
    // auto-refresh still on its way) is dropped.
    const seq = (this.listSeq = (this.listSeq || 0) + 1);
    try {
      const d = await api('GET', `v1/runs?limit=${PAGE}&offset=${this.offset}`);
      if (seq !== this.listSeq) return;
      const runs = listOf(d, ['runs', 'items', 'data', 'results']);
      this.total = d && typeof d.total === 'number' ? d.total : (d && typeof d.count === 'number' ? d.count : null);
      if (runs.length === 0 && this.offset > 0 && (this.total === null || this.offset >= this.total)) {
        this.offset = Math.max(0, this.offset - PAGE);
        if (this.total !== 0) { this.loadList(); return; }
      }
      this.renderList(runs);
      this.fillDetails(runs);
      if (this.active && !this.current && runs.some((r) => !TERMINAL.has(r.status))) {
        this.listTimer = setTimeout(() => this.loadList(), 2000);
      }
    } catch (err) {
      if (seq === this.listSeq) status.textContent = `Could not list the runs: ${describeError(err)}`;
    }
  }

  // The list may carry runs without their configuration; the agents and
  // repetitions then come from each run's own record (cached once it ended).
  async fillDetails(runs) {
    this.details = this.details || new Map();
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

  renderList(runs) {
    this.tableBody.textContent = '';
    this.empty.hidden = runs.length > 0 || this.offset > 0;
    for (const run of runs) {
      const tr = document.createElement('tr');
      tr.dataset.runId = String(run.id);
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
      td(formatDate(runCreated(run)));
      td(statusBadge(run.status));
      td('', 'agents').append(...agentTags(runAgents(run)));
      td(String(runReps(run)), 'num reps');
      const { completed, total } = progressOf(run);
      const prog = document.createElement('progress');
      prog.max = Math.max(1, total);
      prog.value = Math.min(completed, Math.max(1, total));
      prog.setAttribute('aria-label', `Progress of ${runName(run)}`);
      const cell = td(prog, 'progress-cell');
      cell.append(` ${completed}/${total}`);
      const open = document.createElement('a');
      open.href = `#runs/${encodeURIComponent(run.id)}`;
      open.className = 'button small';
      open.textContent = 'Open';
      open.setAttribute('aria-label', `Open run ${runName(run)}`);
      td(open);
      this.tableBody.append(tr);
    }
    const page = Math.floor(this.offset / PAGE) + 1;
    const pages = this.total !== null ? Math.max(1, Math.ceil(this.total / PAGE)) : null;
    this.pageLabel.textContent = pages ? `page ${page} of ${pages} (${this.total} runs)` : `page ${page}`;
    this.prev.disabled = this.offset === 0;
    this.next.disabled = this.total !== null ? this.offset + PAGE >= this.total : runs.length < PAGE;
  }

  // ---- starting a run ----
  async start() {
    const request = this.form.value();
    if (!request) return;
    this.form.clearErrors();
    const status = document.getElementById('run-status');
    const submit = document.getElementById('run-submit');
    submit.disabled = true;
    status.textContent = 'Submitting…';
    try {
      const d = await api('POST', 'v1/runs', request);
      status.textContent = `Run ${shortId(d.id)} is ${d.status || 'queued'}.`;
      this.track(d.id, request.name || '(untitled)');
      this.offset = 0;
      this.loadList();
    } catch (err) {
      status.textContent = 'The run was not started.';
      this.form.showApiError(err);
      if (!err.path) this.form.showFormError(describeError(err));
    } finally {
      submit.disabled = false;
    }
  }

  // A progress card for a started run, polled until the run ends.
  track(id, name) {
    const card = document.createElement('div');
    card.className = 'progress-card';
    card.dataset.runId = String(id);
    const barId = `run-progress-${String(id).replace(/[^a-zA-Z0-9_-]/g, '_')}`;
    card.innerHTML = '';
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
    text.textContent = 'queued';
    const open = document.createElement('a');
    open.href = `#runs/${encodeURIComponent(id)}`;
    open.className = 'button small';
    open.textContent = 'Open';
    const close = document.createElement('button');
    close.type = 'button';
    close.className = 'small subtle';
    close.textContent = 'Dismiss';
    close.setAttribute('aria-label', `Dismiss the progress of run ${id}`);
    close.addEventListener('click', () => { clearTimeout(entry.timer); entry.stopped = true; card.remove(); this.tracked.delete(id); });
    card.append(label, bar, text, open, close);
    this.progressList.prepend(card);
    const entry = { card, bar, text, timer: null, errors: 0, stopped: false };
    this.tracked.set(id, entry);
    const poll = async () => {
      if (entry.stopped) return;
      try {
        const run = await api('GET', `v1/runs/${encodeURIComponent(id)}`);
        entry.errors = 0;
        const { completed, total } = progressOf(run);
        bar.max = Math.max(1, total);
        bar.value = Math.min(completed, bar.max);
        card.dataset.status = run.status;
        const why = run.error_message || (run.error && (run.error.message || run.error));
        text.textContent = `${run.status}: ${completed} of ${total} repetitions${why && run.status !== 'done' ? ` (${why})` : ''}`;
        if (TERMINAL.has(run.status)) {
          if (run.status === 'done') { bar.value = bar.max; }
          if (this.active && !this.current) this.loadList();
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

  // ---- one run ----
  closeRun() {
    if (this.current) clearTimeout(this.current.timer);
    this.current = null;
  }

  async openRun(id) {
    this.closeRun();
    clearTimeout(this.listTimer);
    this.listView.hidden = true;
    this.detailView.hidden = false;
    const state = { id, run: null, timer: null, series: null };
    this.current = state;
    document.getElementById('run-title').textContent = `Run ${shortId(id)}`;
    document.getElementById('run-meta').textContent = '';
    document.getElementById('run-detail-error').hidden = true;
    document.querySelector('#run-summary-table thead').textContent = '';
    document.querySelector('#run-summary-table tbody').textContent = '';
    document.querySelector('#run-extra-table thead').textContent = '';
    document.querySelector('#run-extra-table tbody').textContent = '';
    this.showReps.checked = false;
    this.repSelect.disabled = true;
    purge(document.getElementById('run-plot'));
    purge(document.getElementById('run-time-plot'));
    document.getElementById('run-detail-status').textContent = 'Loading…';
    await this.refreshRun(state);
  }

  async refreshRun(state) {
    if (this.current !== state) return;
    const statusEl = document.getElementById('run-detail-status');
    let run;
    try {
      run = await api('GET', `v1/runs/${encodeURIComponent(state.id)}`);
    } catch (err) {
      if (this.current !== state) return;
      this.showDetailError(err.status === 404 ? `There is no run ${state.id} (it may have been deleted).` : describeError(err));
      statusEl.textContent = '';
      return;
    }
    if (this.current !== state) return;
    state.run = run;
    this.renderMeta(run);
    const { completed, total } = progressOf(run);
    const progress = document.getElementById('run-detail-progress');
    const bar = document.getElementById('run-detail-progress-bar');
    progress.hidden = run.status === 'done';
    bar.max = Math.max(1, total);
    bar.value = Math.min(completed, bar.max);
    document.getElementById('run-detail-progress-text').textContent = `${run.status}: ${completed} of ${total}`;
    if (!TERMINAL.has(run.status)) {
      statusEl.textContent = `The run is ${run.status}; the page updates when it is done.`;
      state.timer = setTimeout(() => this.refreshRun(state), POLL_MS);
      return;
    }
    statusEl.textContent = run.status === 'done' ? '' : `The run ended as ${run.status}.`;
    this.renderSummary(run);
    try {
      await this.prepareSeries(state);
      if (this.current !== state) return;
      this.renderFigures();
    } catch (err) {
      if (this.current === state) this.showDetailError(`Could not draw the trajectories: ${describeError(err)}`);
    }
  }

  showDetailError(message) {
    const el = document.getElementById('run-detail-error');
    el.textContent = message;
    el.hidden = false;
  }

  renderMeta(run) {
    document.getElementById('run-title').textContent = `${runName(run)}`;
    const meta = document.getElementById('run-meta');
    meta.textContent = '';
    const add = (k, v) => {
      const dt = document.createElement('dt');
      dt.textContent = k;
      const dd = document.createElement('dd');
      if (v instanceof Node) dd.append(v); else dd.textContent = v;
      meta.append(dt, dd);
    };
    const idCode = document.createElement('code');
    idCode.textContent = String(run.id);
    add('Id', idCode);
    add('Status', statusBadge(run.status));
    add('Created', formatDate(runCreated(run)));
    const agents = document.createElement('span');
    agents.append(...agentTags(runAgents(run)));
    add('Agents', agents);
    add('Repetitions', String(runReps(run)));
    const seed = run.seed ?? (run.config && run.config.seed);
    if (seed !== undefined) add('Seed', String(seed));
    const preset = run.preset ?? (run.config && run.config.preset);
    if (preset) add('Preset', String(preset));
    const steps = run.config && run.config.scenario && run.config.scenario.steps;
    if (steps !== undefined) add('Steps', String(steps));
    if (run.started_at) add('Started', formatDate(run.started_at));
    if (run.finished_at) add('Finished', formatDate(run.finished_at));
    if (run.config_hash) {
      const code = document.createElement('code');
      code.textContent = String(run.config_hash).slice(0, 12);
      code.title = `SHA-256 of the stored configuration: ${run.config_hash}`;
      add('Config', code);
    }
    const error = run.error_message || run.error;
    if (error) add('Error', typeof error === 'string' ? error : (error.message || JSON.stringify(error)));
    if (run.reason) add('Reason', String(run.reason));
  }

  renderSummary(run) {
    const entries = summaryEntries(run.summary);
    const thead = document.querySelector('#run-summary-table thead');
    const tbody = document.querySelector('#run-summary-table tbody');
    thead.textContent = '';
    tbody.textContent = '';
    const hr = document.createElement('tr');
    for (const h of ['Agent', ...METRICS.map((m) => m[1])]) {
      const th = document.createElement('th');
      th.scope = 'col';
      if (h !== 'Agent') th.className = 'num';
      th.textContent = h;
      hr.append(th);
    }
    thead.append(hr);
    for (const { name, stats } of entries) {
      const tr = document.createElement('tr');
      tr.dataset.agent = name;
      const th = document.createElement('th');
      th.scope = 'row';
      th.append(swatch(name), ` ${name}`);
      tr.append(th);
      for (const [key] of METRICS) {
        const td = document.createElement('td');
        td.className = 'num';
        td.dataset.metric = key;
        const v = stats[key];
        if (typeof v === 'number') td.dataset.value = String(v);
        const seKey = key.replace(/_mean$/, '_se');
        const se = seKey !== key ? stats[seKey] : undefined;
        td.textContent = key === 'lost_fraction' && typeof v === 'number'
          ? `${fmt(v * 100, 3)} %`
          : `${fmt(v)}${typeof se === 'number' ? ` ± ${fmt(se, 2)}` : ''}`;
        tr.append(td);
      }
      tbody.append(tr);
    }
    if (entries.length === 0) {
      const tr = document.createElement('tr');
      const td = document.createElement('td');
      td.colSpan = METRICS.length + 1;
      td.textContent = run.status === 'done' ? 'The server sent no summary.' : 'No summary: the run did not finish.';
      tr.append(td);
      tbody.append(tr);
    }
    // Everything else the server reports as a scalar per agent.
    const known = new Set(['name', 'agent', ...METRICS.map((m) => m[0]), ...METRICS.map((m) => m[0].replace(/_mean$/, '_se'))]);
    const extra = [];
    for (const { stats } of entries) {
      for (const [k, v] of Object.entries(stats)) if (!known.has(k) && (typeof v === 'number' || typeof v === 'string') && !extra.includes(k)) extra.push(k);
    }
    const ehead = document.querySelector('#run-extra-table thead');
    const ebody = document.querySelector('#run-extra-table tbody');
    ehead.textContent = '';
    ebody.textContent = '';
    document.getElementById('run-extra-details').hidden = extra.length === 0;
    const er = document.createElement('tr');
    for (const h of ['Agent', ...extra]) { const th = document.createElement('th'); th.scope = 'col'; if (h !== 'Agent') th.className = 'num'; th.textContent = h.replace(/_/g, ' '); er.append(th); }
    ehead.append(er);
    for (const { name, stats } of entries) {
      const tr = document.createElement('tr');
      const th = document.createElement('th');
      th.scope = 'row';
      th.append(swatch(name), ` ${name}`);
      tr.append(th);
      for (const k of extra) { const td = document.createElement('td'); td.className = 'num'; td.textContent = fmt(stats[k]); tr.append(td); }
      ebody.append(tr);
    }
  }

  // All trajectories of a run (cached), fetched per agent.
  trajectories(run) {
    const id = run.id;
    if (!this.trajCache.has(id)) {
      const agents = runAgents(run);
      const p = Promise.all(agents.map((a) => allPages(`v1/runs/${encodeURIComponent(id)}/trajectories?agent=${encodeURIComponent(a)}`)
        .then((list) => list.map((t) => ({ ...t, agent: t.agent === '?' ? a : t.agent })))))
        .then((lists) => lists.flat());
      p.catch(() => this.trajCache.delete(id));
      this.trajCache.set(id, p);
    }
    return this.trajCache.get(id);
  }

  // Figure 3's series per agent: from the summary when it has them, else
  // computed here from the stored trajectories.
  async prepareSeries(state) {
    const run = state.run;
    const entries = summaryEntries(run.summary);
    const series = [];
    let missing = entries.length === 0;
    for (const { name, stats } of entries) {
      const trueMean = pick(stats, SERIES_KEYS.trueMean);
      const trueSe = pick(stats, SERIES_KEYS.trueSe);
      const estMean = pick(stats, SERIES_KEYS.estMean);
      const estSe = pick(stats, SERIES_KEYS.estSe);
      if (!trueMean || !trueSe || !estMean) { missing = true; break; }
      series.push({ name, trueMean: trueMean.map(pos), trueSe: trueSe.map(sePos), estMean: estMean.map(pos), estSe: estSe ? estSe.map(sePos) : null, source: 'summary' });
    }
    if (missing) {
      const trajs = await this.trajectories(run);
      series.length = 0;
      const agents = runAgents(run);
      for (const name of agents) {
        // Like the server's summary: over the repetitions that ran every step.
        const all = trajs.filter((t) => t.agent === name);
        const longest = Math.max(0, ...all.map((t) => (t.trial.true_states || []).length));
        const complete = all.filter((t) => (t.trial.true_states || []).length === longest && !(t.trial.status && t.trial.status.ok === false));
        const mine = complete.length ? complete : all;
        if (!mine.length) continue;
        const truth = meanAndSe(mine.map((t) => t.trial.true_states.map(pos)));
        const est = meanAndSe(mine.map((t) => (t.trial.estimates || []).map(pos)));
        series.push({ name, trueMean: truth.mean, trueSe: truth.se, estMean: est.mean, estSe: est.se, source: 'trajectories' });
      }
    }
    state.series = series;
    const reps = Number(runReps(run)) || 0;
    this.repSelect.textContent = '';
    const all = document.createElement('option');
    all.value = 'all';
    all.textContent = 'all';
    this.repSelect.append(all);
    for (let r = 0; r < reps; r++) {
      const o = document.createElement('option');
      o.value = String(r);
      o.textContent = String(r + 1);
      this.repSelect.append(o);
    }
  }

  async renderFigures() {
    const state = this.current;
    if (!state || !state.series) return;
    const run = state.run;
    const scenario = (run.config && run.config.scenario) || {};
    const traces = [];
    const markers = [];
    const stations = stationsOf(scenario.model);
    if (stations.length) markers.push(stationTrace(stations));
    traces.push(...keepOutTraces(scenario.constraints));
    const x0 = scenario.initial_state || (state.series[0] && state.series[0].trueMean[0]);
    if (x0) markers.push(pointTrace('start', 'start', x0, 'circle-open'));
    const goal = goalPosition({ goal: scenario.goal, model: scenario.model });
    if (goal) markers.push(pointTrace('goal', 'goal', goal, 'star'));

    if (this.showReps.checked) {
      let trajs;
      try {
        trajs = await this.trajectories(run);
      } catch (err) {
        this.showDetailError(`Could not load the repetitions: ${describeError(err)}`);
        trajs = [];
      }
      if (this.current !== state) return;
      const which = this.repSelect.value;
      for (const s of state.series) {
        const mine = trajs.filter((t) => t.agent === s.name && (which === 'all' || String(t.rep) === which));
        const xs = [];
        const ys = [];
        for (const t of mine) {
          for (const row of t.trial.true_states) { xs.push(row[0]); ys.push(row[1]); }
          xs.push(null); ys.push(null);
        }
        traces.push({
          type: 'scatter', mode: 'lines', name: `${s.name} repetitions`, legendgroup: s.name, showlegend: false,
          x: xs, y: ys, line: { color: withAlpha(agentColor(s.name), which === 'all' ? 0.3 : 0.8), width: 1 },
          hoverinfo: 'skip', meta: { kind: 'repetitions', agent: s.name },
        });
      }
    }

    for (const s of state.series) {
      const color = agentColor(s.name);
      const rib = ribbonPolygon(s.trueMean, s.trueSe);
      traces.push({
        type: 'scatter', mode: 'lines', name: `${s.name} ±1 SE`, legendgroup: s.name, showlegend: false,
        x: rib.x, y: rib.y, fill: 'toself', fillcolor: withAlpha(color, 0.22), line: { width: 0, color },
        hoverinfo: 'skip', meta: { kind: 'ribbon', agent: s.name },
      });
      traces.push({
        type: 'scatter', mode: 'lines+markers', name: `${s.name} mean true`, legendgroup: s.name,
        x: s.trueMean.map((p) => p[0]), y: s.trueMean.map((p) => p[1]), customdata: s.trueMean.map((_, t) => t),
        line: { color, width: 2.5 }, marker: { size: 4, color },
        hovertemplate: `${s.name} mean true, step %{customdata}: (%{x:.4g}, %{y:.4g})<extra></extra>`,
        meta: { kind: 'mean-true', agent: s.name, source: s.source },
      });
      traces.push({
        type: 'scatter', mode: 'lines', name: `${s.name} mean estimate`, legendgroup: s.name,
        x: s.estMean.map((p) => p[0]), y: s.estMean.map((p) => p[1]),
        line: { color, width: 1.8, dash: 'dash' },
        hovertemplate: `${s.name} mean estimate: (%{x:.4g}, %{y:.4g})<extra></extra>`,
        meta: { kind: 'mean-estimate', agent: s.name, source: s.source },
      });
    }
    draw(document.getElementById('run-plot'), traces.concat(markers), baseLayout({
      title: { text: 'Mean trajectories (Figure 3)', x: 0.02, font: { size: 15 } },
      xaxis: axis('x1'),
      yaxis: axis('x2', { scaleanchor: 'x', scaleratio: 1 }),
      legend: { orientation: 'v', x: 1.01, y: 1, xanchor: 'left', font: { size: 12 } },
      margin: { l: 56, r: 8, t: 40, b: 48 },
    }));

    // x1(t) and x2(t) with their standard-error bands.
    const tt = [];
    for (const s of state.series) {
      const color = agentColor(s.name);
      const steps = s.trueMean.map((_, t) => t);
      for (const c of [0, 1]) {
        const yaxis = c === 0 ? 'y' : 'y2';
        const up = s.trueMean.map((p, t) => p[c] + s.trueSe[t][c]);
        const lo = s.trueMean.map((p, t) => p[c] - s.trueSe[t][c]);
        tt.push({
          type: 'scatter', mode: 'lines', x: steps.concat([...steps].reverse()), y: up.concat(lo.reverse()), yaxis,
          fill: 'toself', fillcolor: withAlpha(color, 0.22), line: { width: 0 }, hoverinfo: 'skip', showlegend: false, legendgroup: s.name,
          meta: { kind: 'time-ribbon', agent: s.name, component: c },
        });
        tt.push({
          type: 'scatter', mode: 'lines', name: s.name, x: steps, y: s.trueMean.map((p) => p[c]), yaxis, legendgroup: s.name,
          showlegend: c === 0, line: { color, width: 2 },
          hovertemplate: `${s.name}, step %{x}: x${c + 1} = %{y:.4g}<extra></extra>`,
          meta: { kind: 'time-mean', agent: s.name, component: c },
        });
      }
    }
    draw(document.getElementById('run-time-plot'), tt, baseLayout({
      title: { text: 'Mean true position per step', x: 0.02, font: { size: 14 } },
      xaxis: axis('step', { anchor: 'y2' }),
      yaxis: axis('x1', { domain: [0.56, 1], anchor: 'x' }),
      yaxis2: axis('x2', { domain: [0, 0.44], anchor: 'x' }),
      legend: { orientation: 'h', x: 0, y: 1.0, yanchor: 'bottom', font: { size: 11 } },
      margin: { l: 56, r: 8, t: 56, b: 40 },
    }));
  }

  // ---- downloads ----
  async downloadJson() {
    const state = this.current;
    if (!state || !state.run) return;
    const status = document.getElementById('run-detail-status');
    try {
      status.textContent = 'Preparing the JSON download…';
      const trajs = await this.trajectories(state.run);
      download(`efeplan-run-${state.id}.json`, JSON.stringify({ run: state.run, trajectories: trajs }, null, 1), 'application/json');
      status.textContent = 'Downloaded the run as JSON.';
    } catch (err) {
      this.showDetailError(`Could not download: ${describeError(err)}`);
    }
  }

  async downloadTrajectoriesCsv() {
    const state = this.current;
    if (!state || !state.run) return;
    const status = document.getElementById('run-detail-status');
    try {
      status.textContent = 'Preparing the CSV download…';
      const trajs = await this.trajectories(state.run);
      const dims = (key, f = (r) => r) => Math.max(0, ...trajs.map((t) => Math.max(0, ...(t.trial[key] || []).map((r) => f(r).length))));
      const nx = dims('true_states');
      const nu = dims('controls');
      const ny = dims('observations');
      const head = ['agent', 'repetition', 'step',
        ...Array.from({ length: nx }, (_, i) => `true_x${i + 1}`),
        ...Array.from({ length: nx }, (_, i) => `estimate_x${i + 1}`),
        ...Array.from({ length: nu }, (_, i) => `control_u${i + 1}`),
        ...Array.from({ length: ny }, (_, i) => `observation_y${i + 1}`)];
      const lines = [csvLine(head)];
      for (const { agent, rep, trial } of trajs) {
        const T = (trial.true_states || []).length;
        for (let t = 0; t < T; t++) {
          const x = trial.true_states[t] || [];
          const e = trial.estimates && trial.estimates[t] ? (Array.isArray(trial.estimates[t]) ? trial.estimates[t] : trial.estimates[t].mean) : [];
          const u = trial.controls && trial.controls[t] ? trial.controls[t] : [];      // applied at step t
          const y = t > 0 && trial.observations && trial.observations[t - 1] ? trial.observations[t - 1] : [];  // measured at step t
          const pad = (row, n) => Array.from({ length: n }, (_, i) => row[i]);
          lines.push(csvLine([agent, rep, t, ...pad(x, nx), ...pad(e, nx), ...pad(u, nu), ...pad(y, ny)]));
        }
      }
      download(`efeplan-run-${state.id}-trajectories.csv`, `${lines.join('\n')}\n`, 'text/csv');
      status.textContent = 'Downloaded the trajectories as CSV (one row per agent, repetition and step).';
    } catch (err) {
      this.showDetailError(`Could not download: ${describeError(err)}`);
    }
  }

  downloadSummaryCsv() {
    const state = this.current;
    if (!state || !state.run) return;
    const entries = summaryEntries(state.run.summary);
    const keys = [];
    for (const { stats } of entries) for (const [k, v] of Object.entries(stats)) if ((typeof v === 'number' || typeof v === 'string') && k !== 'name' && k !== 'agent' && !keys.includes(k)) keys.push(k);
    const lines = [csvLine(['agent', ...keys]), ...entries.map(({ name, stats }) => csvLine([name, ...keys.map((k) => stats[k])]))];
    download(`efeplan-run-${state.id}-summary.csv`, `${lines.join('\n')}\n`, 'text/csv');
    document.getElementById('run-detail-status').textContent = 'Downloaded the summary as CSV.';
  }

  // ---- deletion ----
  confirmDelete() {
    const state = this.current;
    if (!state) return;
    const dialog = document.getElementById('confirm-dialog');
    const name = state.run ? runName(state.run) : state.id;
    document.getElementById('confirm-text').textContent = `Delete the run "${name}" (${state.id}) with all its stored trajectories? A running run is cancelled. This cannot be undone.`;
    const onClose = async () => {
      dialog.removeEventListener('close', onClose);
      if (dialog.returnValue !== 'confirm' || this.current !== state) return;
      try {
        await api('DELETE', `v1/runs/${encodeURIComponent(state.id)}`);
        this.trajCache.delete(state.id);
        const entry = this.tracked.get(state.id);
        if (entry) { entry.stopped = true; clearTimeout(entry.timer); entry.card.remove(); this.tracked.delete(state.id); }
        document.getElementById('run-status').textContent = `Run ${shortId(state.id)} deleted.`;
        this.navigate('#runs');
      } catch (err) {
        this.showDetailError(`Could not delete the run: ${describeError(err)}`);
      }
    };
    dialog.returnValue = '';
    dialog.addEventListener('close', onClose);
    dialog.showModal();
  }
}
