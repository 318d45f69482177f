// The Plan view: a form for POST /v1/plan built from GET /v1/capabilities
// and prefilled with the paper's first planning step, and the planned
// trajectory drawn on equal axes. Every plan is kept and overlaid, so
// switching approximations or ambiguity and planning again compares them;
// a plan of another set-up draws its own stations and goal in its colour.
// Start, goal and stations are placed by clicking or dragging on the plot;
// "Run this set-up" takes the form into a Monte Carlo run.

import { api, describeError } from './api.js';
import { agentColor, objectiveAgent, swatch, withAlpha } from './colors.js';
import { loadCapabilities } from './capabilities.js';
import { RequestForm, getAt, setAt } from './forms.js';
import { ellipsePoints, fmt } from './geometry.js';
import { fitDimensions, goalPosition, modelFields, stationsOf } from './model.js';
import { objectiveFields, solverFields } from './objective.js';
import { axis, baseLayout, draw, keepOutTraces, pointTrace, stationTrace } from './plots.js';
import { paperPlanRequest } from './presets.js';
import { Placer } from './scenario.js';
import { keepOutFields, keepOutTargets, placeKeepOut } from './keepout.js';

const ARROW_SCALE = 0.15;   // plane units per unit of control in the arrows
const DASHES = ['solid', 'dash', 'dot', 'dashdot'];
const TERM_COLORS = { risk: '#3b3f45', ambiguity: '#8a9099', control: '#c8ccd2' };
const LOG_2PI = Math.log(2 * Math.PI);

const emptyNote = (text) => ({
  text, xref: 'paper', yref: 'paper', x: 0.5, y: 0.5, showarrow: false, font: { size: 14, color: '#5f6670' },
});

export const PLAN_PATHS = { model: '/model', mean: '/belief/mean', cov: '/belief/cov', goal: '/goal', bounds: '/control_bounds' };

// The constant of the control term -log N(u | 0, eta^-1 I) per step:
// (D_u / 2) log(2 pi / eta); the rest is (eta / 2) |u|^2.
export function controlConstant(du, eta) { return 0.5 * du * (LOG_2PI - Math.log(eta)); }

// The 2 x 2 block of a covariance at the position indices.
export function block(cov, pos) {
  return [[cov[pos[0]][pos[0]], cov[pos[0]][pos[1]]], [cov[pos[1]][pos[0]], cov[pos[1]][pos[1]]]];
}

const setupKey = (r) => JSON.stringify({ model: r.model, goal: r.goal, constraints: r.constraints });

// Fields of the belief and the goal (shared with the Runs form's custom set-up).
export function beliefGoalFields(caps, { model = '/model', mean = '/belief/mean', cov = '/belief/cov', goal = '/goal', beliefGroup = 'Belief at the start' } = {}) {
  const labels = (r) => caps.stateLabels(getAt(r, `${model}/dynamics`)).join(', ');
  const outputs = (r) => caps.outputs(getAt(r, `${model}/sensor`));
  const hasMean = (r) => { const g = getAt(r, goal); return Boolean(g && g.mean !== undefined); };
  return [
    { group: beliefGroup, path: mean, label: (r) => `Mean (${labels(r)})`, kind: 'vector' },
    { group: beliefGroup, path: cov, label: (r) => `Covariance (${caps.layout(getAt(r, `${model}/dynamics`)).dim} x ${caps.layout(getAt(r, `${model}/dynamics`)).dim})`, kind: 'matrix' },
    { group: 'Goal prior', path: `${goal}/state`, label: (r) => `Goal state x* (${labels(r)})`, kind: 'vector', help: 'The goal mean is g(x*) in observation space.', when: (r) => !hasMean(r) },
    { group: 'Goal prior', path: `${goal}/mean`, label: (r) => `Goal mean (${outputs(r).map((o) => o.name).join(', ')})`, kind: 'vector', when: hasMean },
    { group: 'Goal prior', path: `${goal}/cov`, label: (r) => `Goal covariance S* (observation space, ${outputs(r).length} x ${outputs(r).length})`, kind: 'matrix', rows: 3 },
  ];
}

export function boundsFields(caps, { model = '/model', bounds = '/control_bounds', group = 'Planning' } = {}) {
  const du = (r) => caps.layout(getAt(r, `${model}/dynamics`)).controlDim;
  return [
    { group, path: `${bounds}/lower`, label: (r) => `Control lower bounds (${du(r)})`, kind: 'vector', optional: true, placeholder: 'unbounded' },
    { group, path: `${bounds}/upper`, label: (r) => `Control upper bounds (${du(r)})`, kind: 'vector', optional: true, placeholder: 'unbounded' },
  ];
}

// Placement on a planar plot of the request's start, goal and stations.
export function placementTargets(caps, request, { model = '/model', goal = '/goal', start = true } = {}) {
  const out = [];
  if (start) out.push({ id: 'start', label: 'the start' });
  const g = getAt(request, goal);
  if (g && Array.isArray(g.state)) out.push({ id: 'goal', label: 'the goal' });
  const sensor = getAt(request, `${model}/sensor`);
  const p = sensor && caps.stationParam(sensor.type);
  if (p && p.kind === 'point') out.push({ id: 'station:0', label: 'the station' });
  if (p && p.kind === 'points') {
    caps.stationList(sensor).forEach((_, k) => out.push({ id: `station:${k}`, label: `station ${k + 1}` }));
    const max = p.schema && p.schema.maxItems;
    if (!max || caps.stationList(sensor).length < max) out.push({ id: 'station:new', label: 'a new station' });
  }
  return out;
}

// Writes a placed point into the request; returns the id now dragged.
export function placeInto(caps, request, id, pt, { model = '/model', goal = '/goal', starts = ['/belief/mean'], fit } = {}) {
  const pos = caps.layout(getAt(request, `${model}/dynamics`)).position;
  const round = (v) => Number(v.toFixed(3));
  const p = [round(pt[0]), round(pt[1])];
  if (id === 'start') {
    for (const path of starts) {
      const m = getAt(request, path);
      if (Array.isArray(m)) { m[pos[0]] = p[0]; m[pos[1]] = p[1]; }
    }
    return id;
  }
  if (id === 'goal') {
    const g = getAt(request, `${goal}/state`);
    if (Array.isArray(g)) { g[pos[0]] = p[0]; g[pos[1]] = p[1]; }
    return id;
  }
  const sensor = getAt(request, `${model}/sensor`);
  const param = sensor && caps.stationParam(sensor.type);
  if (!param) return id;
  if (param.kind === 'point') {
    const s = Array.isArray(sensor[param.name]) ? sensor[param.name] : [0, 0];
    s[0] = p[0]; s[1] = p[1];
    sensor[param.name] = s;
    return id;
  }
  const list = Array.isArray(sensor[param.name]) ? sensor[param.name] : (sensor[param.name] = []);
  if (id === 'station:new') {
    const dim = (param.schema && param.schema.items && param.schema.items.minItems) || 2;
    list.push(Array.from({ length: dim }, (_, i) => (i < 2 ? p[i] : 0)));
    if (fit) fit(request);
    return `station:${list.length - 1}`;
  }
  const k = Number(id.split(':')[1]);
  if (list[k]) { list[k][0] = p[0]; list[k][1] = p[1]; }
  return id;
}

export class PlanView {
  constructor({ navigate, runs } = {}) {
    this.navigate = navigate;
    this.runs = runs;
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
    this.drawn = false;
    document.getElementById('plan-arrow-scale').textContent = String(ARROW_SCALE);
    this.submit.disabled = true;
    this.ready = loadCapabilities().then((caps) => this.setup(caps)).catch((err) => {
      this.status.textContent = `Could not load the server's capabilities: ${describeError(err)}`;
      throw err;
    });
  }

  setup(caps) {
    this.caps = caps;
    const fit = (r) => fitDimensions(r, caps, PLAN_PATHS);
    this.fit = fit;
    const fields = [
      ...modelFields(caps, '/model', fit),
      ...beliefGoalFields(caps),
      ...objectiveFields(caps),
      { group: 'Planning', path: '/horizon', label: 'Horizon (steps)', kind: 'int' },
      ...boundsFields(caps),
      ...keepOutFields(caps, '/constraints'),
      ...solverFields(caps),
    ];
    const initial = paperPlanRequest();
    fit(initial);
    this.form = new RequestForm({
      prefix: 'plan',
      container: document.getElementById('plan-fields'),
      raw: document.getElementById('plan-raw'),
      rawError: document.getElementById('plan-raw-error'),
      formError: document.getElementById('plan-form-error'),
      fields,
      initial,
      onChange: () => { this.placer.fill(); this.scheduleScene(); },
    });
    this.placer = new Placer({
      plot: this.plot,
      select: document.getElementById('plan-place'),
      targets: () => [...placementTargets(caps, this.form.request), ...keepOutTargets(caps, this.form.request, '/constraints')],
      place: (id, p, { final }) => {
        const now = placeKeepOut(this.form.request, '/constraints', id, p) || placeInto(caps, this.form.request, id, p, { fit });
        this.form.refresh();
        if (final) this.form.onChange(this.form.request);
        else this.renderTrajectories();
        return now;
      },
      onMode: () => this.renderTrajectories(),
    });
    document.getElementById('plan-form').addEventListener('submit', (ev) => { ev.preventDefault(); this.run(); });
    document.getElementById('plan-clear').addEventListener('click', () => this.clear());
    document.getElementById('plan-reset').addEventListener('click', () => { const r = paperPlanRequest(); fit(r); this.form.set(r); });
    document.getElementById('plan-to-run').addEventListener('click', () => this.toRun());
    this.barsSelect.addEventListener('change', () => { this.barsPlan = Number(this.barsSelect.value); this.renderTerms(); });
    this.submit.disabled = false;
    if (this.shown) this.renderAll();
  }

  // Called when the tab shows.
  show() {
    this.shown = true;
    if (this.form && !this.drawn) { this.renderAll(); this.drawn = true; }
  }

  scheduleScene() {
    clearTimeout(this.sceneTimer);
    this.sceneTimer = setTimeout(() => { if (this.drawn) this.renderTrajectories(); }, 250);
  }

  // The form's set-up as a Monte Carlo run: the belief mean is the true
  // start, the objective the one agent.
  toRun() {
    const r = this.form.value();
    if (!r || !this.runs) return;
    const scenario = {
      model: r.model,
      initial_state: r.belief.mean,
      belief: r.belief,
      goal: r.goal,
      horizon: r.horizon,
    };
    if (r.control_bounds) scenario.control_bounds = r.control_bounds;
    if (r.solver) scenario.solver = r.solver;
    if (r.constraints) scenario.constraints = r.constraints;
    const name = objectiveAgent(r.objective, this.caps);
    const agent = r.objective && r.objective.agent !== undefined && Object.keys(r.objective).length === 1
      ? r.objective.agent : { name, objective: r.objective };
    this.runs.useRequest({ name: `${name} from the Plan view`, scenario, agents: [agent], repetitions: 10, seed: 1 });
    if (this.navigate) this.navigate('#runs');
  }

  async run() {
    const request = this.form.value();
    if (!request) return;
    this.form.clearErrors();
    this.submit.disabled = true;
    this.status.textContent = 'Planning…';
    this.status.classList.add('busy');
    const started = performance.now();
    try {
      const response = await api('POST', 'v1/plan', request);
      const agent = request.objective ? objectiveAgent(request.objective, this.caps) : 'custom';
      const same = this.plans.filter((p) => p.agent === agent).length;
      const plan = {
        id: ++this.counter,
        agent,
        color: agentColor(agent),
        dash: DASHES[same % DASHES.length],
        request,
        response,
        layout: this.caps.layout(request.model.dynamics),
      };
      this.plans.push(plan);
      this.barsPlan = plan.id;
      const ms = performance.now() - started;
      const ko = response.keep_out;
      const infeasible = response.solver && response.solver.status === 'infeasible';
      const koText = ko ? ` Keep-out: largest P(in a disk) ${fmt(ko.largest_probability, 3)} against the limit ${fmt(ko.max_probability, 3)}${infeasible ? ': no plan keeps every disk\'s probability under the limit; this is the least-violating plan' : ''}.` : '';
      this.status.textContent = `Plan #${plan.id} (${agent}): ${response.solver ? response.solver.status : 'done'}; round trip ${ms.toFixed(0)} ms.${koText}`;
      this.status.classList.toggle('status-warning', infeasible);
      this.renderAll();
    } catch (err) {
      this.status.textContent = 'The plan failed.';
      this.form.showApiError(err);
      if (!err.path) this.form.showFormError(describeError(err));
    } finally {
      this.status.classList.remove('busy');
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
    if (!this.form) return;
    this.drawn = true;
    this.renderTrajectories();
    this.renderTerms();
    this.renderControls();
    this.renderTable();
  }

  renderTrajectories() {
    if (!this.form) return;
    const caps = this.caps;
    const req = this.form.request;
    const traces = [];
    const markers = [];
    const pos = caps.layout(req.model && req.model.dynamics).position;
    const stations = stationsOf(caps, req.model);
    if (stations.length) markers.push(stationTrace(stations));
    traces.push(...keepOutTraces(req.constraints));
    const m0 = req.belief && Array.isArray(req.belief.mean) ? req.belief.mean : null;
    const start = m0 ? [m0[pos[0]], m0[pos[1]]] : null;
    if (start && start.every((v) => typeof v === 'number')) markers.push(pointTrace('start', 'start (belief mean)', start, 'circle-open'));
    const goal = goalPosition(caps, req, req.model);
    if (goal) markers.push(pointTrace('goal', 'goal', goal, 'star', '#1f2328'));
    const S0 = req.belief && req.belief.cov;
    try {
      if (start && Array.isArray(S0)) {
        const e = ellipsePoints(start, block(S0, pos));
        traces.push({
          type: 'scatter', mode: 'lines', name: 'belief 1-sigma', x: e.x, y: e.y,
          line: { color: '#5f6670', width: 1.5, dash: 'dash' }, hoverinfo: 'skip', meta: { kind: 'belief-ellipse' },
        });
      }
    } catch { /* a covariance being typed: drawn once it parses */ }

    const current = setupKey(req);
    for (const plan of this.plans) {
      const ppos = plan.layout.position;
      const steps = plan.response.steps || [];
      const means = steps.map((s) => [s.state.mean[ppos[0]], s.state.mean[ppos[1]]]);
      const m = plan.request.belief.mean;
      const from = [m[ppos[0]], m[ppos[1]]];
      const group = `plan-${plan.id}`;
      const name = `#${plan.id} ${plan.agent}`;
      // A plan of another set-up shows its own stations and goal.
      if (setupKey(plan.request) !== current) {
        const st = stationsOf(caps, plan.request.model);
        if (st.length) {
          markers.push({
            type: 'scatter', mode: 'markers', name: `${name} set-up`, legendgroup: group, x: st.map((s) => s[0]), y: st.map((s) => s[1]),
            marker: { symbol: 'square-open', size: 12, color: plan.color, line: { width: 2 } },
            hovertemplate: `${name}: station (%{x:.3g}, %{y:.3g})<extra></extra>`, meta: { kind: 'plan-station', plan: plan.id },
          });
        }
        for (const t of keepOutTraces(plan.request.constraints)) {
          markers.push({ ...t, name: `${name} keep-out`, legendgroup: group, showlegend: false, fill: 'none', line: { color: plan.color, width: 1.5, dash: 'dash' }, meta: { kind: 'plan-keep-out', plan: plan.id } });
        }
        const g = goalPosition(caps, plan.request, plan.request.model);
        if (g) {
          markers.push({
            type: 'scatter', mode: 'markers', name: `${name} goal`, legendgroup: group, showlegend: false, x: [g[0]], y: [g[1]],
            marker: { symbol: 'star-open', size: 13, color: plan.color, line: { width: 2 } },
            hovertemplate: `${name}: goal (%{x:.3g}, %{y:.3g})<extra></extra>`, meta: { kind: 'plan-goal', plan: plan.id },
          });
        }
      }
      // Ellipses first so the means draw on top.
      const ex = [];
      const ey = [];
      for (const s of steps) {
        const e = ellipsePoints([s.state.mean[ppos[0]], s.state.mean[ppos[1]]], block(s.state.cov, ppos), 48);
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
        x: [from[0], means.length ? means[0][0] : from[0]], y: [from[1], means.length ? means[0][1] : from[1]],
        line: { color: plan.color, width: 1.5, dash: 'dot' }, hoverinfo: 'skip', meta: { kind: 'plan-link', plan: plan.id },
      });
      traces.push({
        type: 'scatter', mode: 'lines+markers', name, legendgroup: group,
        x: means.map((p) => p[0]), y: means.map((p) => p[1]),
        customdata: means.map((_, k) => (steps[k].keep_out_probability !== undefined ? [k + 1, steps[k].keep_out_probability, steps[k].keep_out_exact_probability] : [k + 1])),
        line: { color: plan.color, width: 2.5, dash: plan.dash },
        marker: { color: plan.color, size: 7 },
        // A 3-D position's other component is in the hover (the plot is planar).
        text: steps.map((st) => ppos.slice(2).map((i) => `${caps.stateLabels(plan.request.model.dynamics)[i]} = ${fmt(st.state.mean[i], 4)}`).join(', ')),
        hovertemplate: `${name}, step %{customdata[0]}: (%{x:.4g}, %{y:.4g})${ppos.length > 2 ? ', %{text}' : ''}${plan.response.keep_out ? '<br>P(in a keep-out disk) ≤ %{customdata[1]:.3g} (bound), %{customdata[2]:.3g} (exact)' : ''}<extra></extra>`,
        meta: { kind: 'plan-means', plan: plan.id, agent: plan.agent },
      });
      // Each control drawn from the position where it is applied (the
      // controls that drive the position axes: u1, u2 for the presets).
      const controls = plan.response.controls || [];
      const ax = [];
      const ay = [];
      const sizes = [];
      controls.forEach((u, k) => {
        const base = k === 0 ? from : means[k - 1];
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

    const labels = caps.stateLabels(req.model && req.model.dynamics);
    const placing = this.placer && this.placer.active();
    const fixed = this.placer ? this.placer.axisRanges() : {};
    // The station, start and goal are drawn last, on top of the plans.
    draw(this.plot, traces.concat(markers), baseLayout({
      title: { text: 'Planned state means', x: 0.02, font: { size: 15 } },
      xaxis: axis(labels[pos[0]], fixed.x || {}),
      yaxis: axis(labels[pos[1]], { scaleanchor: 'x', scaleratio: 1, ...(fixed.y || {}) }),
      legend: { orientation: 'v', x: 1.01, y: 1, xanchor: 'left', font: { size: 12 } },
      margin: { l: 56, r: 8, t: 40, b: 48 },
      dragmode: placing ? false : 'zoom',
      uirevision: 'plan',
    }));
  }

  selectedPlan() {
    return this.plans.find((p) => p.id === this.barsPlan) || this.plans[this.plans.length - 1] || null;
  }

  // Risk, ambiguity and the control term without its constant
  // (D_u / 2) log(2 pi / eta), which is the same at every step and every
  // plan of one eta and would dwarf the rest (20.26 nats for the paper).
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
    const eta = plan ? this.eta(plan.request) : null;
    const c = plan ? controlConstant(plan.layout.controlDim, eta) : 0;
    const x = steps.map((_, k) => k + 1);
    const term = (key, label, f = (v) => v) => ({
      type: 'bar', name: label, x, y: steps.map((s) => f(s[key])),
      marker: { color: TERM_COLORS[key], line: { color: '#1f2328', width: 0.5 } },
      hovertemplate: `${label}, step %{x}: %{y:.5g}<extra></extra>`,
      meta: { kind: `term-${key}`, plan: plan ? plan.id : null, constant: key === 'control' ? c : 0 },
    });
    document.getElementById('plan-control-constant').textContent = plan
      ? `The control bars are (eta/2)|u|^2: the constant (D_u/2) log(2 pi/eta) = ${fmt(c, 5)} nats per step (D_u = ${plan.layout.controlDim}, eta = ${fmt(eta, 3)}) is left out.`
      : 'The control bars leave out the constant (D_u/2) log(2 pi/eta) of every step.';
    const traces = [term('risk', 'risk'), term('ambiguity', 'ambiguity'), term('control', 'control (η/2)|u|²', (v) => v - c)];
    const ko = plan && plan.response.keep_out;
    if (ko) {
      traces.push({
        type: 'scatter', mode: 'lines+markers', name: 'P(in keep-out) bound', x, y: steps.map((st) => st.keep_out_probability), yaxis: 'y2',
        line: { color: '#b42318', width: 2 }, marker: { size: 6, color: '#b42318' },
        hovertemplate: 'P(in a keep-out disk), step %{x}: ≤ %{y:.3g}<extra></extra>', meta: { kind: 'keep-out-probability', plan: plan.id },
      }, {
        type: 'scatter', mode: 'lines', name: `limit ${fmt(ko.max_probability, 3)}`, x: [0.5, steps.length + 0.5], y: [ko.max_probability, ko.max_probability], yaxis: 'y2',
        line: { color: '#b42318', width: 1, dash: 'dot' }, hoverinfo: 'skip', meta: { kind: 'keep-out-limit', plan: plan.id },
      });
    }
    draw(this.bars, traces, baseLayout({
      barmode: 'group',
      ...(ko ? { yaxis2: axis('P(keep-out)', { overlaying: 'y', side: 'right', range: [0, Math.min(1, Math.max(ko.max_probability, ...ko.probability) * 1.15)], showgrid: false, nticks: 4, tickformat: '.2~f' }) } : {}),
      annotations: plan ? [] : [emptyNote('No plan yet')],
      xaxis: axis('step', { dtick: 1, ...(plan ? {} : { range: [0.5, 5.5] }) }),
      yaxis: axis('nats', { zeroline: true, zerolinecolor: '#9aa0a6' }),
      margin: { l: 56, r: ko ? 56 : 8, t: 30, b: 40 },
      legend: { orientation: 'h', x: 0, y: 1.02, yanchor: 'bottom', xanchor: 'left', font: { size: 12 } },
    }));
  }

  eta(request) {
    const o = request.objective || {};
    if (typeof o.control_precision === 'number') return o.control_precision;
    const a = o.agent !== undefined && this.caps.agent(o.agent);
    if (a && a.objective && typeof a.objective.control_precision === 'number') return a.objective.control_precision;
    const s = this.caps.schemas.ObjectiveExplicit;
    return (s && s.properties.control_precision.default) || 1e-8;
  }

  // One panel per control component, with the bounds (dotted).
  renderControls() {
    const traces = [];
    const du = Math.max(1, ...this.plans.map((p) => p.layout.controlDim), this.form ? this.caps.layout(this.form.request.model && this.form.request.model.dynamics).controlDim : 2);
    let maxT = this.plans.length ? 1 : 5;
    const shapes = [];
    for (const plan of this.plans) {
      const u = plan.response.controls || [];
      maxT = Math.max(maxT, u.length);
      const x = u.map((_, k) => k + 1);
      for (let c = 0; c < plan.layout.controlDim; c++) {
        traces.push({
          type: 'scatter', mode: 'lines+markers', name: `#${plan.id} ${plan.agent}`, legendgroup: `plan-${plan.id}`,
          showlegend: c === 0, x, y: u.map((row) => row[c]), xaxis: 'x', yaxis: c === 0 ? 'y' : `y${c + 1}`,
          line: { color: plan.color, width: 2, dash: plan.dash, shape: 'linear' }, marker: { size: 5, color: plan.color },
          hovertemplate: `#${plan.id} ${plan.agent}, step %{x}: u${c + 1} = %{y:.4g}<extra></extra>`,
          meta: { kind: 'plan-control', plan: plan.id, component: c },
        });
      }
    }
    const last = this.plans[this.plans.length - 1];
    const cb = last ? last.request.control_bounds : (this.form && this.form.request.control_bounds);
    for (let c = 0; c < du; c++) {
      const yref = c === 0 ? 'y' : `y${c + 1}`;
      if (this.plans.length === 0) traces.push({ type: 'scatter', mode: 'lines', x: [null], y: [null], yaxis: yref, showlegend: false, hoverinfo: 'skip' });
      for (const b of cb ? [cb.lower, cb.upper] : []) {
        if (!Array.isArray(b) || typeof b[c] !== 'number') continue;
        shapes.push({ type: 'line', xref: 'paper', x0: 0, x1: 1, yref, y0: b[c], y1: b[c], line: { color: '#9aa0a6', width: 1, dash: 'dot' } });
      }
    }
    const gap = 0.08;
    const h = (1 - gap * (du - 1)) / du;
    const layout = baseLayout({
      title: { text: 'Planned controls', x: 0.02, font: { size: 14 } },
      xaxis: axis('step', { dtick: 1, range: [0.5, maxT + 0.5], anchor: du > 1 ? `y${du}` : 'y' }),
      shapes,
      showlegend: false,
      annotations: this.plans.length ? [] : [{ ...emptyNote('No plan yet'), y: 0.78 }],
      margin: { l: 56, r: 8, t: 34, b: 40 },
    });
    for (let c = 0; c < du; c++) {
      const top = 1 - c * (h + gap);
      layout[c === 0 ? 'yaxis' : `yaxis${c + 1}`] = axis(`u${c + 1}`, { domain: [Math.max(0, top - h), top], anchor: 'x', ...(this.plans.length ? {} : { range: [-1.2, 1.2] }) });
    }
    draw(this.controlsPlot, traces, layout);
    document.getElementById('plan-controls-caption').textContent = `Planned controls ${Array.from({ length: du }, (_, i) => `u${i + 1}`).join(', ')} per step with the control bounds (dotted).`;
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
      if (!o.agent) obj.title = `${o.approximation}, ambiguity ${o.ambiguity === false ? 'off' : 'on'}`;
      td(String(plan.request.horizon), 'num');
      const c = controlConstant(plan.layout.controlDim, this.eta(plan.request));
      for (const k of ['total', 'risk', 'ambiguity']) td(fmt(r.efe ? r.efe[k] : null, 6), 'num');
      // The control total without its constant, as in the bars.
      td(fmt(r.efe ? r.efe.control - c * (r.steps || []).length : null, 6), 'num').title = `with the constant: ${fmt(r.efe ? r.efe.control : null, 6)}`;
      const st = td('');
      st.dataset.status = s.status || '';
      const badge = document.createElement('span');
      badge.className = `badge badge-${s.status === 'infeasible' ? 'failed' : (s.status === 'converged' ? 'done' : 'unknown')}`;
      badge.textContent = s.status || '—';
      st.append(badge);
      if (s.status !== 'infeasible' && s.converged === false) st.append(' (not converged)');
      if (s.message) st.title = s.message;
      // The keep-out bound: the largest over steps and disks, against the limit.
      const ko = r.keep_out;
      const kc = td(ko ? `${fmt(ko.largest_probability, 3)} ${ko.satisfied ? '≤' : '>'} ${fmt(ko.max_probability, 3)}` : '—', 'num');
      if (ko) {
        kc.dataset.value = String(ko.largest_probability);
        kc.classList.toggle('violated', !ko.satisfied);
        kc.title = `P(in a disk) per step (bound): ${(ko.probability || []).map((v) => fmt(v, 3)).join(', ')}`;
      }
      td(s.evaluations === undefined ? '—' : String(s.evaluations), 'num');
      td(fmt(s.time_ms, 3), 'num');
      const actions = td('', 'actions');
      const showBtn = document.createElement('button');
      showBtn.type = 'button';
      showBtn.className = 'small';
      showBtn.textContent = 'Terms';
      showBtn.setAttribute('aria-label', `Show the per-step terms of plan ${plan.id}`);
      showBtn.addEventListener('click', () => { this.barsPlan = plan.id; this.renderTerms(); });
      const use = document.createElement('button');
      use.type = 'button';
      use.className = 'small';
      use.textContent = 'Edit';
      use.title = 'Put this plan\'s request back into the form';
      use.setAttribute('aria-label', `Edit the request of plan ${plan.id}`);
      use.addEventListener('click', () => this.form.set(plan.request));
      const rm = document.createElement('button');
      rm.type = 'button';
      rm.className = 'small subtle';
      rm.textContent = '✕';
      rm.title = 'Remove this plan';
      rm.setAttribute('aria-label', `Remove plan ${plan.id}`);
      rm.addEventListener('click', () => this.remove(plan.id));
      actions.append(showBtn, ' ', use, ' ', rm);
      this.tableBody.append(tr);
    }
  }
}

export { setAt };
