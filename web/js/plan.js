// The Plan view: a form for POST /v1/plan prefilled with the paper's first
// planning step, and the planned trajectory drawn on equal axes. Every plan
// is kept and overlaid, so switching ET1 / ET2 / UT or ambiguity and planning
// again compares them; "Clear plans" starts over.

import { api, describeError } from './api.js';
import { agentColor, objectiveAgent, swatch, withAlpha } from './colors.js';
import { RequestForm } from './forms.js';
import { ellipsePoints, fmt, positionBlock } from './geometry.js';
import { SENSOR_TYPES, goalPosition, observationDim, resizeDiagonal, stationsOf } from './model.js';
import { axis, baseLayout, draw, keepOutTraces, pointTrace, stationTrace } from './plots.js';
import { paperPlanRequest } from './presets.js';

const ARROW_SCALE = 0.15;   // plane units per unit of control in the arrows
const DASHES = ['solid', 'dash', 'dot', 'dashdot'];
const TERM_COLORS = { risk: '#3b3f45', ambiguity: '#8a9099', control: '#c8ccd2' };

const emptyNote = (text) => ({
  text, xref: 'paper', yref: 'paper', x: 0.5, y: 0.5, showarrow: false, font: { size: 14, color: '#5f6670' },
});

const hasPreset = (r) => Boolean(r.model && r.model.dynamics && r.model.dynamics.preset !== undefined);
const sensorType = (r) => (r.model && r.model.sensor && r.model.sensor.type) || 'range_bearing';
const usesAgent = (r) => Boolean(r.objective && r.objective.agent !== undefined);
const approximation = (r) => (r.objective && r.objective.approximation) || 'ET2';

const FIELDS = [
  { group: 'Dynamics', path: '/model/dynamics/preset', label: 'Preset', kind: 'select', options: [['double_integrator_2d', 'double integrator (2-D)']], when: hasPreset },
  { group: 'Dynamics', path: '/model/dynamics/dt', label: 'Time step dt', kind: 'number', when: hasPreset },
  { group: 'Dynamics', path: '/model/dynamics/sigma', label: 'Process noise sigma (per axis)', kind: 'vector', when: hasPreset },
  { group: 'Dynamics', path: '/model/dynamics/A', label: 'A (state transition)', kind: 'matrix', when: (r) => !hasPreset(r) },
  { group: 'Dynamics', path: '/model/dynamics/B', label: 'B (control input)', kind: 'matrix', when: (r) => !hasPreset(r) },
  { group: 'Dynamics', path: '/model/dynamics/Q', label: 'Q (process noise covariance)', kind: 'matrix', when: (r) => !hasPreset(r) },
  {
    group: 'Sensor', path: '/model/sensor/type', label: 'Sensor', kind: 'select', options: SENSOR_TYPES,
    onSet: (r) => {
      const s = r.model.sensor;
      if (s.type === 'beacons' && !Array.isArray(s.stations)) s.stations = [Array.isArray(s.station) ? s.station : [0, 0]];
      if (s.type !== 'beacons' && s.type !== 'position' && !Array.isArray(s.station)) s.station = [0, 0];
      s.R = resizeDiagonal(s.R, observationDim(s), 1e-6);
    },
  },
  { group: 'Sensor', path: '/model/sensor/station', label: 'Station position', kind: 'vector', when: (r) => !['beacons', 'position'].includes(sensorType(r)) },
  { group: 'Sensor', path: '/model/sensor/stations', label: 'Stations (one per row)', kind: 'matrix', rows: 3, when: (r) => sensorType(r) === 'beacons' },
  { group: 'Sensor', path: '/model/sensor/R', label: 'R (measurement noise covariance)', kind: 'matrix', rows: 2 },
  { group: 'Belief at the start', path: '/belief/mean', label: 'Mean m0 (x1, x2, v1, v2)', kind: 'vector' },
  { group: 'Belief at the start', path: '/belief/cov', label: 'Covariance S0', kind: 'matrix' },
  { group: 'Goal prior', path: '/goal/state', label: 'Goal state x*', kind: 'vector', help: 'The goal mean is g(x*) in observation space.', when: (r) => !(r.goal && r.goal.mean !== undefined) },
  { group: 'Goal prior', path: '/goal/mean', label: 'Goal mean (observation space)', kind: 'vector', when: (r) => Boolean(r.goal && r.goal.mean !== undefined) },
  { group: 'Goal prior', path: '/goal/cov', label: 'Goal covariance S* (observation space)', kind: 'matrix', rows: 2 },
  { group: 'Objective', path: '/objective/agent', label: 'Agent', kind: 'select', options: ['EFE1', 'EFE2', 'EFER', 'EFEU', 'MPC'], when: usesAgent },
  {
    group: 'Objective', path: '/objective/approximation', label: 'Approximation', kind: 'select',
    options: [['ET1', 'ET1: first-order Taylor'], ['ET2', 'ET2: second-order Taylor'], ['UT', 'UT: unscented transform']],
    when: (r) => !usesAgent(r),
  },
  { group: 'Objective', path: '/objective/ambiguity', label: 'Include the ambiguity term', kind: 'checkbox', defaultValue: true, when: (r) => !usesAgent(r) },
  { group: 'Objective', path: '/objective/control_precision', label: 'Control precision eta', kind: 'number', optional: true },
  { group: 'Objective', path: '/objective/wrap_angles', label: 'Wrap bearing differences into (-pi, pi]', kind: 'checkbox', defaultValue: true },
  { group: 'Objective', path: '/objective/ut/alpha', label: 'UT alpha', kind: 'number', optional: true, when: (r) => !usesAgent(r) && approximation(r) === 'UT' },
  { group: 'Objective', path: '/objective/ut/beta', label: 'UT beta', kind: 'number', optional: true, when: (r) => !usesAgent(r) && approximation(r) === 'UT' },
  { group: 'Objective', path: '/objective/ut/kappa', label: 'UT kappa', kind: 'number', optional: true, when: (r) => !usesAgent(r) && approximation(r) === 'UT' },
  { group: 'Planning', path: '/horizon', label: 'Horizon (steps)', kind: 'int' },
  { group: 'Planning', path: '/control_bounds/lower', label: 'Control lower bounds', kind: 'vector', optional: true, placeholder: 'unbounded' },
  { group: 'Planning', path: '/control_bounds/upper', label: 'Control upper bounds', kind: 'vector', optional: true, placeholder: 'unbounded' },
  { group: 'Planning', path: '/solver/algorithm', label: 'Solver algorithm', kind: 'text', optional: true },
  { group: 'Planning', path: '/solver/max_evaluations', label: 'Maximum evaluations', kind: 'int', optional: true },
  { group: 'Planning', path: '/solver/time_limit_ms', label: 'Time limit (ms)', kind: 'number', optional: true },
];

export class PlanView {
  constructor() {
    this.plot = document.getElementById('plan-plot');
    this.bars = document.getElementById('plan-bars');
    this.controlsPlot = document.getElementById('plan-controls');
    this.barsSelect = document.getElementById('plan-bars-select');
    this.tableBody = document.querySelector('#plan-table tbody');
    this.empty = document.getElementById('plan-empty');
    this.status = document.getElementById('plan-status');
    this.submit = document.getElementById('plan-submit');
    this.plans = [];
    this.counter = 0;
    this.barsPlan = null;
    document.getElementById('plan-arrow-scale').textContent = String(ARROW_SCALE);

    this.form = new RequestForm({
      prefix: 'plan',
      container: document.getElementById('plan-fields'),
      raw: document.getElementById('plan-raw'),
      rawError: document.getElementById('plan-raw-error'),
      formError: document.getElementById('plan-form-error'),
      fields: FIELDS,
      initial: paperPlanRequest(),
      onChange: () => this.scheduleScene(),
    });

    document.getElementById('plan-form').addEventListener('submit', (ev) => { ev.preventDefault(); this.run(); });
    document.getElementById('plan-clear').addEventListener('click', () => this.clear());
    document.getElementById('plan-reset').addEventListener('click', () => this.form.set(paperPlanRequest()));
    this.barsSelect.addEventListener('change', () => { this.barsPlan = Number(this.barsSelect.value); this.renderTerms(); });
    this.drawn = false;
  }

  // Called when the tab shows.
  show() {
    if (!this.drawn) { this.renderAll(); this.drawn = true; }
  }

  scheduleScene() {
    clearTimeout(this.sceneTimer);
    this.sceneTimer = setTimeout(() => { if (this.drawn) this.renderTrajectories(); }, 250);
  }

  async run() {
    const request = this.form.value();
    if (!request) return;
    this.form.clearErrors();
    this.submit.disabled = true;
    this.status.textContent = 'Planning…';
    const started = performance.now();
    try {
      const response = await api('POST', 'v1/plan', request);
      const agent = request.objective ? objectiveAgent(request.objective) : 'custom';
      const same = this.plans.filter((p) => p.agent === agent).length;
      const plan = {
        id: ++this.counter,
        agent,
        color: agentColor(agent),
        dash: DASHES[same % DASHES.length],
        request,
        response,
      };
      this.plans.push(plan);
      this.barsPlan = plan.id;
      const ms = performance.now() - started;
      this.status.textContent = `Plan #${plan.id} (${agent}): ${response.solver ? response.solver.status : 'done'}; round trip ${ms.toFixed(0)} ms.`;
      this.renderAll();
    } catch (err) {
      this.status.textContent = 'The plan failed.';
      this.form.showApiError(err);
      if (!err.path) this.form.showFormError(describeError(err));
    } finally {
      this.submit.disabled = false;
    }
  }

  clear() {
    this.plans = [];
    this.barsPlan = null;
    this.status.textContent = 'Plans cleared.';
    this.renderAll();
  }

  remove(id) {
    this.plans = this.plans.filter((p) => p.id !== id);
    if (this.barsPlan === id) this.barsPlan = this.plans.length ? this.plans[this.plans.length - 1].id : null;
    this.renderAll();
  }

  renderAll() {
    this.renderTrajectories();
    this.renderTerms();
    this.renderControls();
    this.renderTable();
  }

  renderTrajectories() {
    const req = this.form.request;
    const traces = [];
    const markers = [];
    const stations = stationsOf(req.model);
    if (stations.length) markers.push(stationTrace(stations));
    traces.push(...keepOutTraces(req.constraints));
    const m0 = req.belief && Array.isArray(req.belief.mean) ? req.belief.mean : null;
    if (m0 && m0.length >= 2) markers.push(pointTrace('start', 'start (belief mean)', m0, 'circle-open'));
    const goal = goalPosition(req);
    if (goal) markers.push(pointTrace('goal', 'goal', goal, 'star', '#1f2328'));
    const S0 = req.belief && req.belief.cov;
    if (m0 && Array.isArray(S0) && S0.length >= 2 && S0[0].length >= 2) {
      const e = ellipsePoints(m0, positionBlock(S0));
      traces.push({
        type: 'scatter', mode: 'lines', name: 'belief 1-sigma', x: e.x, y: e.y,
        line: { color: '#5f6670', width: 1.5, dash: 'dash' }, hoverinfo: 'skip', meta: { kind: 'belief-ellipse' },
      });
    }

    for (const plan of this.plans) {
      const steps = plan.response.steps || [];
      const means = steps.map((s) => s.state.mean);
      const start = plan.request.belief.mean;
      const group = `plan-${plan.id}`;
      const name = `#${plan.id} ${plan.agent}`;
      // Ellipses first so the means draw on top.
      const ex = [];
      const ey = [];
      for (const s of steps) {
        const e = ellipsePoints(s.state.mean, positionBlock(s.state.cov), 48);
        ex.push(...e.x, null);
        ey.push(...e.y, null);
      }
      traces.push({
        type: 'scatter', mode: 'lines', name: `${name} 1-sigma`, legendgroup: group, showlegend: false,
        x: ex, y: ey, line: { color: withAlpha(plan.color, 0.55), width: 1, dash: plan.dash },
        fill: 'toself', fillcolor: withAlpha(plan.color, 0.06), hoverinfo: 'skip',
        meta: { kind: 'plan-ellipses', plan: plan.id },
      });
      traces.push({
        type: 'scatter', mode: 'lines', legendgroup: group, showlegend: false,
        x: [start[0], means.length ? means[0][0] : start[0]], y: [start[1], means.length ? means[0][1] : start[1]],
        line: { color: plan.color, width: 1.5, dash: 'dot' }, hoverinfo: 'skip', meta: { kind: 'plan-link', plan: plan.id },
      });
      traces.push({
        type: 'scatter', mode: 'lines+markers', name, legendgroup: group,
        x: means.map((m) => m[0]), y: means.map((m) => m[1]),
        customdata: means.map((_, k) => k + 1),
        line: { color: plan.color, width: 2.5, dash: plan.dash },
        marker: { color: plan.color, size: 7 },
        hovertemplate: `${name}, step %{customdata}: (%{x:.4g}, %{y:.4g})<extra></extra>`,
        meta: { kind: 'plan-means', plan: plan.id, agent: plan.agent },
      });
      // Each control drawn from the position where it is applied.
      const controls = plan.response.controls || [];
      const ax = [];
      const ay = [];
      const sizes = [];
      controls.forEach((u, k) => {
        const base = k === 0 ? start : means[k - 1];
        if (!base) return;
        ax.push(base[0], base[0] + ARROW_SCALE * u[0], null);
        ay.push(base[1], base[1] + ARROW_SCALE * (u.length > 1 ? u[1] : 0), null);
        sizes.push(0, 9, 0);
      });
      traces.push({
        type: 'scatter', mode: 'lines+markers', name: `${name} controls`, legendgroup: group, showlegend: false,
        x: ax, y: ay, line: { color: plan.color, width: 1.5 },
        marker: { symbol: 'arrow', angleref: 'previous', size: sizes, color: plan.color },
        hoverinfo: 'skip', meta: { kind: 'plan-controls', plan: plan.id },
      });
    }

    // The station, start and goal are drawn last, on top of the plans.
    draw(this.plot, traces.concat(markers), baseLayout({
      title: { text: 'Planned state means', x: 0.02, font: { size: 15 } },
      xaxis: axis('x1'),
      yaxis: axis('x2', { scaleanchor: 'x', scaleratio: 1 }),
      legend: { orientation: 'v', x: 1.01, y: 1, xanchor: 'left', font: { size: 12 } },
      margin: { l: 56, r: 8, t: 40, b: 48 },
    }));
  }

  selectedPlan() {
    return this.plans.find((p) => p.id === this.barsPlan) || this.plans[this.plans.length - 1] || null;
  }

  renderTerms() {
    this.barsSelect.textContent = '';
    for (const p of this.plans) {
      const o = document.createElement('option');
      o.value = String(p.id);
      o.textContent = `plan #${p.id} (${p.agent})`;
      this.barsSelect.append(o);
    }
    this.barsSelect.disabled = this.plans.length === 0;
    const plan = this.selectedPlan();
    if (plan) this.barsSelect.value = String(plan.id);
    const steps = plan ? plan.response.steps || [] : [];
    const x = steps.map((_, k) => k + 1);
    const term = (key, label) => ({
      type: 'bar', name: label, x, y: steps.map((s) => s[key]),
      marker: { color: TERM_COLORS[key], line: { color: '#1f2328', width: 0.5 } },
      hovertemplate: `${label}, step %{x}: %{y:.5g}<extra></extra>`,
      meta: { kind: `term-${key}`, plan: plan ? plan.id : null },
    });
    draw(this.bars, [term('risk', 'risk'), term('ambiguity', 'ambiguity'), term('control', 'control')], baseLayout({
      barmode: 'group',
      annotations: plan ? [] : [emptyNote('No plan yet')],
      xaxis: axis('step', { dtick: 1, ...(plan ? {} : { range: [0.5, 5.5] }) }),
      yaxis: axis('nats', { zeroline: true, zerolinecolor: '#9aa0a6' }),
      margin: { l: 56, r: 8, t: 30, b: 40 },
      legend: { orientation: 'h', x: 0, y: 1.02, yanchor: 'bottom', xanchor: 'left', font: { size: 12 } },
    }));
  }

  renderControls() {
    const traces = [];
    let lower = null;
    let upper = null;
    let maxT = this.plans.length ? 1 : 5;
    for (const plan of this.plans) {
      const u = plan.response.controls || [];
      maxT = Math.max(maxT, u.length);
      const x = u.map((_, k) => k + 1);
      const cb = plan.request.control_bounds;
      if (cb) { lower = cb.lower || lower; upper = cb.upper || upper; }
      for (const c of [0, 1]) {
        traces.push({
          type: 'scatter', mode: 'lines+markers', name: `#${plan.id} ${plan.agent}`, legendgroup: `plan-${plan.id}`,
          showlegend: c === 0, x, y: u.map((row) => row[c]), xaxis: 'x', yaxis: c === 0 ? 'y' : 'y2',
          line: { color: plan.color, width: 2, dash: plan.dash, shape: 'linear' }, marker: { size: 5, color: plan.color },
          hovertemplate: `#${plan.id} ${plan.agent}, step %{x}: u${c + 1} = %{y:.4g}<extra></extra>`,
          meta: { kind: 'plan-control', plan: plan.id, component: c },
        });
      }
    }
    if (this.plans.length === 0) {
      // Empty placeholders so both panels show their axes before the first plan.
      for (const yaxis of ['y', 'y2']) traces.push({ type: 'scatter', mode: 'lines', x: [null], y: [null], yaxis, showlegend: false, hoverinfo: 'skip' });
    }
    const shapes = [];
    for (const [bounds, c] of [[lower, 0], [upper, 0], [lower, 1], [upper, 1]]) {
      if (!bounds || typeof bounds[c] !== 'number') continue;
      shapes.push({
        type: 'line', xref: 'paper', x0: 0, x1: 1, yref: c === 0 ? 'y' : 'y2', y0: bounds[c], y1: bounds[c],
        line: { color: '#9aa0a6', width: 1, dash: 'dot' },
      });
    }
    draw(this.controlsPlot, traces, baseLayout({
      title: { text: 'Planned controls', x: 0.02, font: { size: 14 } },
      xaxis: axis('step', { dtick: 1, range: [0.5, maxT + 0.5], anchor: 'y2' }),
      yaxis: axis('u1', { domain: [0.56, 1], anchor: 'x', ...(this.plans.length ? {} : { range: [-1.2, 1.2] }) }),
      yaxis2: axis('u2', { domain: [0, 0.44], anchor: 'x', ...(this.plans.length ? {} : { range: [-1.2, 1.2] }) }),
      shapes,
      showlegend: false,
      annotations: this.plans.length ? [] : [{ ...emptyNote('No plan yet'), y: 0.78 }],
      margin: { l: 56, r: 8, t: 34, b: 40 },
    }));
  }

  renderTable() {
    this.tableBody.textContent = '';
    this.empty.hidden = this.plans.length > 0;
    for (const plan of this.plans) {
      const r = plan.response;
      const s = r.solver || {};
      const tr = document.createElement('tr');
      tr.dataset.plan = String(plan.id);
      const td = (text, cls) => {
        const c = document.createElement('td');
        c.textContent = text;
        if (cls) c.className = cls;
        tr.append(c);
        return c;
      };
      td(`#${plan.id}`);
      const obj = td('');
      obj.append(swatch(plan.agent), document.createTextNode(` ${plan.agent}`));
      const o = plan.request.objective || {};
      if (!o.agent) obj.title = `${o.approximation || 'ET2'}, ambiguity ${o.ambiguity === false ? 'off' : 'on'}`;
      td(String(plan.request.horizon), 'num');
      for (const k of ['total', 'risk', 'ambiguity', 'control']) td(fmt(r.efe ? r.efe[k] : null, 6), 'num');
      const st = td(`${s.status || '—'}${s.converged === false ? ' (not converged)' : ''}`);
      if (s.message) st.title = s.message;
      td(s.evaluations === undefined ? '—' : String(s.evaluations), 'num');
      td(fmt(s.time_ms, 3), 'num');
      const actions = td('', 'actions');
      const showBtn = document.createElement('button');
      showBtn.type = 'button';
      showBtn.className = 'small';
      showBtn.textContent = 'Terms';
      showBtn.setAttribute('aria-label', `Show the per-step terms of plan ${plan.id}`);
      showBtn.addEventListener('click', () => { this.barsPlan = plan.id; this.renderTerms(); });
      const rm = document.createElement('button');
      rm.type = 'button';
      rm.className = 'small subtle';
      rm.textContent = '✕';
      rm.title = 'Remove this plan';
      rm.setAttribute('aria-label', `Remove plan ${plan.id}`);
      rm.addEventListener('click', () => this.remove(plan.id));
      actions.append(showBtn, ' ', rm);
      this.tableBody.append(tr);
    }
  }
}
