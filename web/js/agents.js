// The Agents view: agents a robot steps through POST /v1/agents/{id}/steps.
// #agents lists them (GET /v1/agents); #agents/<id> is one agent's live
// picture from its history (GET /v1/agents/{id}/steps): the true path where
// the client reported it (`true_state`), the believed positions with their
// 1-sigma ellipses, the horizon planned at the chosen step, the controls,
// and per step the planned EFE terms. It polls for new steps every second
// while shown; the slider picks the step.

import { api, describeError } from './api.js';
import { ellipsePoints, fmt, positionBlock } from './geometry.js';
import { controlConstant } from './plan.js';
import { axis, baseLayout, draw, keepOutTraces, pointTrace, purge, stationTrace } from './plots.js';

const POLL_MS = 1000;
const PAGE = 1000;

function sensorStations(model) {
  const s = model && model.sensor;
  if (!s) return [];
  if (Array.isArray(s.stations)) return s.stations.filter((p) => Array.isArray(p) && p.length >= 2);
  if (Array.isArray(s.station) && s.station.length >= 2) return [s.station];
  return [];
}

export class AgentsView {
  constructor({ navigate }) {
    this.navigate = navigate;
    this.listView = document.getElementById('agents-list-view');
    this.detailView = document.getElementById('agent-detail-view');
    this.status = document.getElementById('agents-status');
    this.slider = document.getElementById('agent-step');
    this.sliderLabel = document.getElementById('agent-step-label');
    this.id = null;
    this.agent = null;
    this.steps = [];
    this.follow = true;  // the slider follows the newest step
    this.timer = null;
    this.slider.addEventListener('input', () => {
      this.follow = Number(this.slider.value) === this.steps.length - 1;
      this.render();
    });
    document.getElementById('agents-refresh').addEventListener('click', () => this.loadList());
    document.getElementById('agent-back').addEventListener('click', () => this.navigate('#agents'));
    this.ready = Promise.resolve();
  }

  show(route) {
    this.stop();
    if (route && route.agentId) {
      this.listView.hidden = true;
      this.detailView.hidden = false;
      this.open(route.agentId);
    } else {
      this.detailView.hidden = true;
      this.listView.hidden = false;
      this.id = null;
      this.loadList();
    }
  }

  hide() { this.stop(); }

  stop() {
    if (this.timer) clearTimeout(this.timer);
    this.timer = null;
  }

  async loadList() {
    const body = document.querySelector('#agents-table tbody');
    try {
      const list = await api('GET', 'v1/agents?limit=100');
      body.replaceChildren();
      for (const a of list.agents) {
        const tr = document.createElement('tr');
        const link = document.createElement('a');
        link.href = `#agents/${encodeURIComponent(a.id)}`;
        link.textContent = a.name || a.id.slice(0, 8);
        const cells = [link, String(a.index), String(a.steps_stored), a.updated_at];
        for (const c of cells) {
          const td = document.createElement('td');
          if (typeof c === 'string') td.textContent = c; else td.append(c);
          tr.append(td);
        }
        body.append(tr);
      }
      this.status.textContent = list.total === 0
        ? 'No agents yet: a robot creates one with POST /v1/agents (examples/robot_loop.py --keep).'
        : `${list.total} agent${list.total === 1 ? '' : 's'} (at most ${list.max_agents}).`;
    } catch (err) {
      this.status.textContent = `Could not list the agents: ${describeError(err)}`;
    }
  }

  async open(id) {
    this.id = id;
    this.agent = null;
    this.steps = [];
    this.follow = true;
    const title = document.getElementById('agent-title');
    const err = document.getElementById('agent-error');
    err.hidden = true;
    try {
      this.agent = await api('GET', `v1/agents/${encodeURIComponent(id)}`);
      title.textContent = `Agent ${this.agent.name || id}`;
      await this.poll();
    } catch (e) {
      err.textContent = `Could not load agent ${id}: ${describeError(e)}`;
      err.hidden = false;
    }
  }

  // New steps since the last poll (the history is oldest first; pruned
  // steps are gone from its start, so a poll reads from the last index seen).
  async poll() {
    const id = this.id;
    if (!id) return;
    try {
      let offset = 0;
      const first = await api('GET', `v1/agents/${encodeURIComponent(id)}/steps?limit=1&offset=0`);
      if (this.id !== id) return;
      const firstIndex = first.steps.length ? first.steps[0].index : 0;
      const have = this.steps.length ? this.steps[this.steps.length - 1].index : firstIndex - 1;
      if (this.steps.length && this.steps[0].index < firstIndex) {
        this.steps = this.steps.filter((s) => s.index >= firstIndex);
      }
      offset = Math.max(0, have + 1 - firstIndex);
      let added = 0;
      for (;;) {
        const page = await api('GET', `v1/agents/${encodeURIComponent(id)}/steps?limit=${PAGE}&offset=${offset}`);
        if (this.id !== id) return;
        this.steps.push(...page.steps);
        added += page.steps.length;
        if (page.next_offset === null || page.steps.length === 0) break;
        offset = page.next_offset;
      }
      if (added > 0 || !this.drawn) this.render();
    } catch (e) {
      document.getElementById('agent-error').textContent = `Could not read the agent's steps: ${describeError(e)}`;
      document.getElementById('agent-error').hidden = false;
    }
    if (this.id === id && !this.detailView.hidden) this.timer = setTimeout(() => this.poll(), POLL_MS);
  }

  render() {
    if (!this.agent || this.steps.length === 0) return;
    const n = this.steps.length;
    this.slider.max = String(n - 1);
    if (this.follow) this.slider.value = String(n - 1);
    const k = Math.min(Number(this.slider.value), n - 1);
    const step = this.steps[k];
    this.sliderLabel.textContent = `step ${step.index} of ${this.steps[n - 1].index}`;
    this.drawPath(k);
    this.drawSeries(k);
    this.drawTable(step);
    this.drawn = true;
    document.getElementById('agent-picture').dataset.steps = String(n);
  }

  drawPath(k) {
    const cfg = this.agent.config || {};
    const upto = this.steps.slice(0, k + 1);
    const traces = [...keepOutTraces(cfg.constraints)];
    const stations = sensorStations(cfg.model);
    if (stations.length) traces.push(stationTrace(stations));
    const truth = upto.filter((s) => Array.isArray(s.true_state));
    if (truth.length) {
      traces.push({
        type: 'scatter', mode: 'lines+markers', name: 'true path',
        x: truth.map((s) => s.true_state[0]), y: truth.map((s) => s.true_state[1]),
        line: { color: '#1f2328', width: 1.5 }, marker: { size: 5 }, meta: { kind: 'true' },
      });
    }
    traces.push({
      type: 'scatter', mode: 'lines+markers', name: 'belief',
      x: upto.map((s) => s.belief.mean[0]), y: upto.map((s) => s.belief.mean[1]),
      line: { color: '#0072B2', width: 2 }, marker: { size: 6 }, meta: { kind: 'belief' },
    });
    upto.forEach((s, i) => {
      const e = ellipsePoints(s.belief.mean, positionBlock(s.belief.cov));
      traces.push({
        type: 'scatter', mode: 'lines', x: e.x, y: e.y, showlegend: i === 0, name: 'belief, 1 sigma',
        line: { color: 'rgba(0, 114, 178, 0.45)', width: 1 }, hoverinfo: 'skip', meta: { kind: 'ellipse' },
      });
    });
    const plan = upto[upto.length - 1].plan;
    if (plan && Array.isArray(plan.steps)) {
      const m0 = upto[upto.length - 1].belief.mean;
      traces.push({
        type: 'scatter', mode: 'lines+markers', name: 'planned horizon',
        x: [m0[0], ...plan.steps.map((p) => p.mean[0])], y: [m0[1], ...plan.steps.map((p) => p.mean[1])],
        line: { color: '#D55E00', width: 2, dash: 'dot' }, marker: { size: 6, symbol: 'diamond' },
        meta: { kind: 'plan' },
      });
    }
    // The server stores where the goal is on the plane (goal_position: the
    // goal's state, or the position its observation mean fixes).
    const goal = Array.isArray(cfg.goal_position) ? cfg.goal_position : null;
    if (goal) traces.push(pointTrace('goal', 'goal', goal, 'star', '#009E73'));
    draw(document.getElementById('agent-path-plot'), traces, baseLayout({
      title: { text: 'Path, belief and plan', font: { size: 14 } },
      xaxis: axis('x1'), yaxis: axis('x2', { scaleanchor: 'x', scaleratio: 1 }),
    }));
  }

  drawSeries(k) {
    const idx = this.steps.map((s) => s.index);
    const u0 = this.steps.map((s) => s.control[0]);
    const u1 = this.steps.map((s) => (s.control.length > 1 ? s.control[1] : null));
    const cursor = { type: 'line', x0: idx[k], x1: idx[k], yref: 'paper', y0: 0, y1: 1, line: { color: '#9aa0a6', dash: 'dot' } };
    draw(document.getElementById('agent-controls-plot'), [
      { type: 'scatter', mode: 'lines+markers', name: 'u1', x: idx, y: u0, line: { shape: 'hv' }, meta: { kind: 'u1' } },
      { type: 'scatter', mode: 'lines+markers', name: 'u2', x: idx, y: u1, line: { shape: 'hv' }, meta: { kind: 'u2' } },
    ], baseLayout({ title: { text: 'Controls answered', font: { size: 14 } }, xaxis: axis('step'), yaxis: axis('control'), shapes: [cursor] }));
    const terms = (name) => this.steps.map((s) => (s.plan && s.plan.efe ? s.plan.efe[name] : null));
    // The control term without its constant: over the horizon T it is
    // T (D_u / 2) log(2 pi / eta) + sum (eta / 2) |u|^2; the constant is
    // stated in the title and stays in the total.
    const cfg = this.agent.config || {};
    const eta = cfg.objective && typeof cfg.objective.control_precision === 'number' ? cfg.objective.control_precision : null;
    const du = this.steps.length ? this.steps[0].control.length : 0;
    const constant = eta && cfg.horizon ? cfg.horizon * controlConstant(du, eta) : 0;
    const control = terms('control').map((v) => (v === null ? null : v - constant));
    const title = constant ? `EFE of each step's plan (control without its constant ${fmt(constant, 4)} nats)` : 'EFE of each step\'s plan';
    draw(document.getElementById('agent-efe-plot'), [
      { type: 'scatter', mode: 'lines', name: 'risk', x: idx, y: terms('risk'), meta: { kind: 'risk' } },
      { type: 'scatter', mode: 'lines', name: 'ambiguity', x: idx, y: terms('ambiguity'), meta: { kind: 'ambiguity' } },
      { type: 'scatter', mode: 'lines', name: constant ? 'control (η/2)|u|²' : 'control', x: idx, y: control, meta: { kind: 'control', constant } },
      { type: 'scatter', mode: 'lines', name: 'total', x: idx, y: terms('total'), line: { width: 3 }, meta: { kind: 'total' } },
    ], baseLayout({ title: { text: title, font: { size: 14 } }, xaxis: axis('step'), yaxis: axis('nats'), shapes: [cursor] }));
  }

  drawTable(step) {
    const rows = [
      ['index', String(step.index)],
      ['observation', step.observation === undefined ? '(creation)' : (step.observation === null ? 'none (predict only)' : step.observation.map((v) => fmt(v)).join(', '))],
      ['applied control', step.applied_control ? step.applied_control.map((v) => fmt(v)).join(', ') : '-'],
      ['belief mean', step.belief.mean.map((v) => fmt(v)).join(', ')],
      ['next control', step.control.map((v) => fmt(v)).join(', ')],
      ['plan', step.plan ? `${step.plan.solver.strategy}, ${step.plan.solver.status}, ${step.plan.solver.evaluations} evaluations` : '-'],
      ['time', step.time_ms ? `${fmt(step.time_ms.total, 3)} ms (filter ${fmt(step.time_ms.filter, 3)}, plan ${fmt(step.time_ms.plan, 3)})` : '-'],
    ];
    const body = document.querySelector('#agent-step-table tbody');
    body.replaceChildren(...rows.map(([k, v]) => {
      const tr = document.createElement('tr');
      const th = document.createElement('th');
      th.scope = 'row';
      th.textContent = k;
      const td = document.createElement('td');
      td.textContent = v;
      tr.append(th, td);
      return tr;
    }));
  }

  close() {
    this.stop();
    this.id = null;
    for (const id of ['agent-path-plot', 'agent-controls-plot', 'agent-efe-plot']) purge(document.getElementById(id));
  }
}
