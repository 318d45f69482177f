// The Runs view's run page: what the run is, its progress with the time
// left, the summary table, Figure 3 (from the summary's trajectory block,
// else computed from the stored trials), the individual repetitions on
// demand (paged, with the count loaded shown), the playback of one
// repetition (fetched alone) with a step slider, downloads and deletion.

import { api, describeError } from './api.js';
import { swatch } from './colors.js';
import { fmt } from './geometry.js';
import { purge } from './plots.js';
import {
  Eta, TERMINAL, allPages, isFraction, summaryMetrics, formatDate, oneTrial, progressOf, runAgents, runName, runReps, runScenario, shortId, summaryEntries,
} from './run-data.js';
import { downloadText, runJson, summaryCsv, trajectoriesCsv } from './run-export.js';
import { drawFigure3, drawPlayback, drawTimePlot, scenarioMarkers, seriesFromSummary, seriesFromTrials } from './run-figures.js';
import { agentTags, statusBadge } from './run-list.js';

const POLL_MS = 500;
const PLAY_MS = 450;
const $ = (id) => document.getElementById(id);

export class RunDetail {
  constructor({ caps, navigate, list }) {
    this.caps = caps;
    this.navigate = navigate;
    this.list = list;
    this.current = null;
    this.trialCache = new Map(); // run id -> Promise of every trial
    this.showReps = $('run-show-reps');
    this.repSelect = $('run-rep-select');
    this.status = $('run-detail-status');
    this.showReps.addEventListener('change', () => { this.repSelect.disabled = !this.showReps.checked; this.renderFigures(); });
    this.repSelect.addEventListener('change', () => this.renderFigures());
    $('run-delete').addEventListener('click', () => this.confirmDelete());
    $('run-cancel').addEventListener('click', () => this.cancel());
    $('run-download-json').addEventListener('click', () => this.download('json'));
    $('run-download-csv').addEventListener('click', () => this.download('csv'));
    $('run-download-summary-csv').addEventListener('click', () => this.download('summary'));
    $('run-play-load').addEventListener('click', () => this.loadPlayback());
    $('run-play-step').addEventListener('input', () => this.renderPlayback());
    $('run-play-button').addEventListener('click', () => this.togglePlay());
  }

  close() {
    if (this.current) { clearTimeout(this.current.timer); this.stopPlay(); }
    this.current = null;
  }

  async open(id) {
    this.close();
    const state = { id, run: null, timer: null, series: null, eta: new Eta(), trial: null };
    this.current = state;
    $('run-title').textContent = `Run ${shortId(id)}`;
    $('run-meta').textContent = '';
    $('run-detail-error').hidden = true;
    for (const sel of ['#run-summary-table thead', '#run-summary-table tbody', '#run-extra-table thead', '#run-extra-table tbody']) document.querySelector(sel).textContent = '';
    this.showReps.checked = false;
    this.repSelect.disabled = true;
    $('run-playback').hidden = true;
    $('run-play-text').textContent = '';
    for (const p of ['run-plot', 'run-time-plot', 'run-playback-plot']) purge($(p));
    this.status.textContent = 'Loading…';
    await this.refresh(state);
  }

  async refresh(state) {
    if (this.current !== state) return;
    let run;
    try {
      run = await api('GET', `v1/runs/${encodeURIComponent(state.id)}`);
    } catch (err) {
      if (this.current !== state) return;
      this.showError(err.status === 404 ? `There is no run ${state.id} (it may have been deleted).` : describeError(err));
      this.status.textContent = '';
      return;
    }
    if (this.current !== state) return;
    state.run = run;
    this.renderMeta(run);
    const { completed, total } = progressOf(run);
    state.eta.add(completed, total, run.status);
    const bar = $('run-detail-progress-bar');
    $('run-detail-progress').hidden = run.status === 'done';
    $('run-cancel').hidden = TERMINAL.has(run.status);
    bar.max = Math.max(1, total);
    bar.value = Math.min(completed, bar.max);
    $('run-detail-progress-text').textContent = `${run.status}: ${completed} of ${total} repetitions${run.status === 'running' ? `, ${state.eta.text()}` : ''}`;
    if (!TERMINAL.has(run.status)) {
      this.status.textContent = `The run is ${run.status}; the page updates when it is done.`;
      state.timer = setTimeout(() => this.refresh(state), POLL_MS);
      return;
    }
    this.status.textContent = run.status === 'done' ? ''
      : (run.status === 'cancelled' ? `The run was cancelled after ${completed} of ${total} repetitions; the summary is of those.` : `The run ended as ${run.status}.`);
    this.renderSummary(run);
    this.fillPlaybackChoices(run);
    try {
      await this.prepareSeries(state);
      if (this.current !== state) return;
      this.renderFigures();
    } catch (err) {
      if (this.current === state) this.showError(`Could not draw the trajectories: ${describeError(err)}`);
    }
  }

  showError(message) {
    const el = $('run-detail-error');
    el.textContent = message;
    el.hidden = false;
  }

  layoutOf(run) {
    const model = runScenario(run).model;
    const pos = this.caps.layout(model && model.dynamics).position;
    const labels = this.caps.stateLabels(model && model.dynamics);
    return { pos, labels: [labels[pos[0]], labels[pos[1]]], positions: pos.map((i) => labels[i]), all: labels };
  }

  renderMeta(run) {
    $('run-title').textContent = runName(run);
    const meta = $('run-meta');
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
    add('Created', formatDate(run.created_at));
    const agents = document.createElement('span');
    agents.append(...agentTags(runAgents(run)));
    add('Agents', agents);
    add('Repetitions', String(runReps(run)));
    const c = run.config || {};
    if (c.seed !== undefined) add('Seed', String(c.seed));
    if (c.preset) add('Preset', String(c.preset));
    const sc = runScenario(run);
    if (sc.steps !== undefined) add('Steps', String(sc.steps));
    if (sc.model && sc.model.sensor) add('Sensor', String(sc.model.sensor.type));
    if (run.config_hash) {
      const code = document.createElement('code');
      code.textContent = String(run.config_hash).slice(0, 12);
      code.title = `SHA-256 of the stored configuration: ${run.config_hash}`;
      add('Config', code);
    }
    if (run.error) add('Error', String(run.error));
  }

  renderSummary(run) {
    const entries = summaryEntries(run.summary);
    const METRICS = summaryMetrics(entries);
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
        td.textContent = isFraction(key) && typeof v === 'number'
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
    const known = new Set(['name', ...METRICS.map((m) => m[0]), ...METRICS.map((m) => m[0].replace(/_mean$/, '_se'))]);
    const extra = [];
    for (const { stats } of entries) {
      for (const [k, v] of Object.entries(stats)) if (!known.has(k) && (typeof v === 'number' || typeof v === 'string') && !extra.includes(k)) extra.push(k);
    }
    const ehead = document.querySelector('#run-extra-table thead');
    const ebody = document.querySelector('#run-extra-table tbody');
    ehead.textContent = '';
    ebody.textContent = '';
    $('run-extra-details').hidden = extra.length === 0;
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

  // Every trial of a run (cached), fetched per agent a page at a time; the
  // status line counts what has arrived.
  trials(run) {
    const id = run.id;
    if (!this.trialCache.has(id)) {
      const agents = runAgents(run);
      const total = agents.length * (Number(runReps(run)) || 0);
      const loaded = new Map();
      const say = () => {
        if (this.current && this.current.id === id) {
          const n = [...loaded.values()].reduce((a, b) => a + b, 0);
          this.status.textContent = `Loading the stored trajectories: ${n} of ${total}…`;
          this.status.classList.add('busy');
        }
      };
      say();
      const p = Promise.all(agents.map((a) => allPages(`v1/runs/${encodeURIComponent(id)}/trajectories?agent=${encodeURIComponent(a)}`, (n) => { loaded.set(a, n); say(); })))
        .then((lists) => {
          if (this.current && this.current.id === id) { this.status.textContent = ''; this.status.classList.remove('busy'); }
          return lists.flat();
        });
      p.catch(() => { this.trialCache.delete(id); this.status.classList.remove('busy'); });
      this.trialCache.set(id, p);
    }
    return this.trialCache.get(id);
  }

  async prepareSeries(state) {
    const run = state.run;
    const entries = summaryEntries(run.summary);
    let series = entries.length ? seriesFromSummary(entries) : null;
    if (!series) series = seriesFromTrials(runAgents(run), await this.trials(run), this.layoutOf(run).pos);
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
    const scenario = runScenario(run);
    const { pos, labels } = this.layoutOf(run);
    const start = Array.isArray(scenario.initial_state) ? [scenario.initial_state[pos[0]], scenario.initial_state[pos[1]]] : (state.series[0] && state.series[0].trueMean[0]);
    const markers = scenarioMarkers(this.caps, scenario, start);
    const reps = [];
    const which = this.repSelect.value;
    if (this.showReps.checked) {
      let trials = [];
      try {
        // One repetition: a request per agent for it alone; all: every page.
        trials = which === 'all' || this.trialCache.has(run.id)
          ? await this.trials(run)
          : (await Promise.all(runAgents(run).map((a) => oneTrial(run.id, a, Number(which))))).filter(Boolean);
      } catch (err) {
        this.showError(`Could not load the repetitions: ${describeError(err)}`);
      }
      if (this.current !== state) return;
      for (const s of state.series) {
        const xs = [];
        const ys = [];
        for (const t of trials.filter((tr) => tr.agent === s.name && (which === 'all' || String(tr.rep) === which))) {
          for (const row of t.true_states) { if (row) { xs.push(row[pos[0]]); ys.push(row[pos[1]]); } }
          xs.push(null); ys.push(null);
        }
        reps.push({ name: s.name, x: xs, y: ys });
      }
    }
    drawFigure3($('run-plot'), { series: state.series, reps, markers, labels, allReps: which === 'all' });
    drawTimePlot($('run-time-plot'), state.series, this.layoutOf(run).positions);
  }

  // ---- playback of one repetition ----
  fillPlaybackChoices(run) {
    const agentSel = $('run-play-agent');
    agentSel.textContent = '';
    for (const a of runAgents(run)) {
      const o = document.createElement('option');
      o.value = a;
      o.textContent = a;
      agentSel.append(o);
    }
    const rep = $('run-play-rep');
    rep.max = String(Math.max(1, Number(runReps(run)) || 1));
    rep.value = '1';
  }

  async loadPlayback() {
    const state = this.current;
    if (!state || !state.run) return;
    this.stopPlay();
    const agent = $('run-play-agent').value;
    const rep = Math.max(1, Math.min(Number($('run-play-rep').max), Math.round(Number($('run-play-rep').value) || 1))) - 1;
    const text = $('run-play-text');
    text.textContent = `Loading repetition ${rep + 1} of ${agent}…`;
    try {
      const trial = await oneTrial(state.id, agent, rep);
      if (this.current !== state) return;
      if (!trial) { text.textContent = `No stored repetition ${rep + 1} of ${agent}.`; return; }
      state.trial = trial;
      const slider = $('run-play-step');
      slider.max = String(Math.max(0, (trial.true_states || []).length - 1));
      slider.value = '0';
      $('run-playback').hidden = false;
      this.renderPlayback();
    } catch (err) {
      text.textContent = `Could not load the repetition: ${describeError(err)}`;
    }
  }

  renderPlayback() {
    const state = this.current;
    if (!state || !state.trial) return;
    const t = Number($('run-play-step').value);
    const scenario = runScenario(state.run);
    const { pos, labels } = this.layoutOf(state.run);
    const start = Array.isArray(scenario.initial_state) ? [scenario.initial_state[pos[0]], scenario.initial_state[pos[1]]] : null;
    const text = drawPlayback($('run-playback-plot'), {
      trial: state.trial, t, pos, labels, markers: scenarioMarkers(this.caps, scenario, start), outputs: this.caps.outputs(scenario.model && scenario.model.sensor),
    });
    $('run-play-step-label').textContent = `step ${t} of ${$('run-play-step').max}`;
    $('run-play-text').textContent = text;
  }

  togglePlay() {
    if (this.playTimer) { this.stopPlay(); return; }
    const slider = $('run-play-step');
    if (Number(slider.value) >= Number(slider.max)) slider.value = '0';
    $('run-play-button').textContent = 'Pause';
    $('run-play-button').setAttribute('aria-pressed', 'true');
    this.playTimer = setInterval(() => {
      if (Number(slider.value) >= Number(slider.max)) { this.stopPlay(); return; }
      slider.value = String(Number(slider.value) + 1);
      this.renderPlayback();
    }, PLAY_MS);
  }

  stopPlay() {
    clearInterval(this.playTimer);
    this.playTimer = null;
    $('run-play-button').textContent = 'Play';
    $('run-play-button').setAttribute('aria-pressed', 'false');
  }

  // ---- downloads ----
  async download(kind) {
    const state = this.current;
    if (!state || !state.run) return;
    const buttons = ['run-download-json', 'run-download-csv', 'run-download-summary-csv'].map($);
    try {
      if (kind === 'summary') {
        downloadText(`efeplan-run-${state.id}-summary.csv`, summaryCsv(state.run.summary), 'text/csv');
        this.status.textContent = 'Downloaded the summary as CSV.';
        return;
      }
      buttons.forEach((b) => { b.disabled = true; });
      $('run-detail-view').setAttribute('aria-busy', 'true');
      const trials = await this.trials(state.run);
      if (kind === 'json') {
        downloadText(`efeplan-run-${state.id}.json`, runJson(state.run, trials), 'application/json');
        this.status.textContent = 'Downloaded the run as JSON.';
      } else {
        downloadText(`efeplan-run-${state.id}-trajectories.csv`, trajectoriesCsv(trials, this.layoutOf(state.run).all), 'text/csv');
        this.status.textContent = 'Downloaded the trajectories as CSV (one row per agent, repetition and step).';
      }
    } catch (err) {
      this.showError(`Could not download: ${describeError(err)}`);
    } finally {
      buttons.forEach((b) => { b.disabled = false; });
      $('run-detail-view').removeAttribute('aria-busy');
    }
  }

  // Stops a queued or running run and keeps what it finished (its summary
  // is of those trials); the page then shows it as cancelled.
  async cancel() {
    const state = this.current;
    if (!state) return;
    const button = $('run-cancel');
    button.disabled = true;
    this.status.textContent = 'Cancelling…';
    try {
      await api('POST', `v1/runs/${encodeURIComponent(state.id)}/cancel`);
      clearTimeout(state.timer);
      this.trialCache.delete(state.id);
      await this.refresh(state);
    } catch (err) {
      // 409: it had finished meanwhile; the page shows how.
      if (err.status === 409) { clearTimeout(state.timer); await this.refresh(state); } else this.showError(`Could not cancel the run: ${describeError(err)}`);
    } finally {
      button.disabled = false;
    }
  }

  // ---- deletion ----
  confirmDelete() {
    const state = this.current;
    if (!state) return;
    const dialog = $('confirm-dialog');
    const name = state.run ? runName(state.run) : state.id;
    $('confirm-title').textContent = 'Delete run?';
    $('confirm-text').textContent = `Delete the run "${name}" (${state.id}) with all its stored trajectories? A running run is cancelled. This cannot be undone.`;
    const onClose = async () => {
      dialog.removeEventListener('close', onClose);
      if (dialog.returnValue !== 'confirm' || this.current !== state) return;
      try {
        await api('DELETE', `v1/runs/${encodeURIComponent(state.id)}`);
        this.trialCache.delete(state.id);
        this.list.forget(state.id);
        $('run-status').textContent = `Run ${shortId(state.id)} deleted.`;
        this.navigate('#runs');
      } catch (err) {
        this.showError(`Could not delete the run: ${describeError(err)}`);
      }
    };
    dialog.returnValue = '';
    dialog.addEventListener('close', onClose);
    dialog.showModal();
  }
}
