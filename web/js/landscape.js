// The Landscape view: the paper's Figure 2. POST /v1/landscape evaluates each
// objective over a grid of positions at a fixed state covariance; the panels
// share one colour scale (stated under the plot) and mark their minimisers.

import { api, describeError } from './api.js';
import { AGENT_ORDER, agentColor, swatch } from './colors.js';
import { RequestForm } from './forms.js';
import { fmt, quantile } from './geometry.js';
import { SENSOR_TYPES, goalPosition, stationsOf } from './model.js';
import { axis, baseLayout, draw } from './plots.js';
import { paperLandscapeRequest } from './presets.js';

const objectiveName = (o) => (typeof o === 'string' ? o : (o && (o.name || o.agent)) || 'objective');
const sensorType = (r) => (r.model && r.model.sensor && r.model.sensor.type) || 'range_bearing';

// Objectives are sent as names ("EFE2") or, when bearings are not wrapped,
// as {"agent": "EFE2", "wrap_angles": false}; the values come back keyed by name.
const objectiveList = (r) => (Array.isArray(r.objectives) ? r.objectives : []);
const isPlain = (r) => objectiveList(r).some((o) => o && typeof o === 'object' && o.wrap_angles === false);
const withWrap = (names, plain) => names.map((n) => (plain ? { agent: n, wrap_angles: false } : n));

const FIELDS = [
  {
    group: 'Objectives', path: '/objectives', label: 'Objectives to evaluate', kind: 'checkset', options: ['EFE1', 'EFER', 'EFE2', 'EFEU'], swatch,
    set: (r, names) => { r.objectives = withWrap(names, isPlain(r)); },
  },
  {
    group: 'Objectives', path: '/objectives#wrap_angles', label: 'Wrap bearing differences into (-pi, pi]', kind: 'checkbox',
    help: 'Off reproduces the paper, whose risk treats the bearing as a plain number.',
    get: (r) => !isPlain(r),
    set: (r, wrap) => { r.objectives = withWrap(objectiveList(r).map(objectiveName), !wrap); },
  },
  { group: 'State covariance', path: '/cov', label: 'S_t at every grid point (Dx x Dx)', kind: 'matrix' },
  { group: 'State covariance', path: '/base_state', label: 'Base state (the grid replaces x1, x2)', kind: 'vector', optional: true, placeholder: 'zeros' },
  { group: 'Grid', path: '/x/min', label: 'x1 from', kind: 'number' },
  { group: 'Grid', path: '/x/max', label: 'x1 to', kind: 'number' },
  { group: 'Grid', path: '/x/n', label: 'x1 points', kind: 'int' },
  { group: 'Grid', path: '/y/min', label: 'x2 from', kind: 'number' },
  { group: 'Grid', path: '/y/max', label: 'x2 to', kind: 'number' },
  { group: 'Grid', path: '/y/n', label: 'x2 points', kind: 'int' },
  { group: 'Sensor', path: '/model/sensor/type', label: 'Sensor', kind: 'select', options: SENSOR_TYPES },
  { group: 'Sensor', path: '/model/sensor/station', label: 'Station position', kind: 'vector', when: (r) => !['beacons', 'position'].includes(sensorType(r)) },
  { group: 'Sensor', path: '/model/sensor/stations', label: 'Stations (one per row)', kind: 'matrix', rows: 3, when: (r) => sensorType(r) === 'beacons' },
  { group: 'Sensor', path: '/model/sensor/R', label: 'R (measurement noise covariance)', kind: 'matrix', rows: 2 },
  { group: 'Goal prior', path: '/goal/state', label: 'Goal state x*', kind: 'vector', when: (r) => !(r.goal && r.goal.mean !== undefined) },
  { group: 'Goal prior', path: '/goal/mean', label: 'Goal mean (observation space)', kind: 'vector', when: (r) => Boolean(r.goal && r.goal.mean !== undefined) },
  { group: 'Goal prior', path: '/goal/cov', label: 'Goal covariance S*', kind: 'matrix', rows: 2 },
];


export class LandscapeView {
  constructor() {
    this.plot = document.getElementById('landscape-plot');
    this.caption = document.getElementById('landscape-caption');
    this.tableBody = document.querySelector('#landscape-table tbody');
    this.status = document.getElementById('landscape-status');
    this.submit = document.getElementById('landscape-submit');
    this.style = document.getElementById('landscape-style');
    this.clip = document.getElementById('landscape-clip');
    this.result = null;
    this.form = new RequestForm({
      prefix: 'landscape',
      container: document.getElementById('landscape-fields'),
      raw: document.getElementById('landscape-raw'),
      rawError: document.getElementById('landscape-raw-error'),
      formError: document.getElementById('landscape-form-error'),
      fields: FIELDS,
      initial: paperLandscapeRequest(),
    });
    document.getElementById('landscape-form').addEventListener('submit', (ev) => { ev.preventDefault(); this.run(); });
    document.getElementById('landscape-reset').addEventListener('click', () => this.form.set(paperLandscapeRequest()));
    this.style.addEventListener('change', () => this.render());
    this.clip.addEventListener('change', () => this.render());
  }

  show() {}

  async run() {
    const request = this.form.value();
    if (!request) return;
    this.form.clearErrors();
    this.submit.disabled = true;
    this.status.textContent = 'Evaluating the grid…';
    const started = performance.now();
    try {
      const response = await api('POST', 'v1/landscape', request);
      this.result = { request, response };
      const n = (response.x || []).length * (response.y || []).length;
      this.status.textContent = `${Object.keys(response.values || {}).length} objectives over ${n} points in ${(performance.now() - started).toFixed(0)} ms.`;
      this.render();
    } catch (err) {
      this.status.textContent = 'The landscape failed.';
      this.form.showApiError(err);
      if (!err.path) this.form.showFormError(describeError(err));
    } finally {
      this.submit.disabled = false;
    }
  }

  // Panels in the order the request named them, else the paper's order.
  names() {
    const { request, response } = this.result;
    const have = Object.keys(response.values || {});
    const asked = (request.objectives || []).map(objectiveName).filter((n) => have.includes(n));
    const rest = have.filter((n) => !asked.includes(n)).sort((a, b) => AGENT_ORDER.indexOf(a) - AGENT_ORDER.indexOf(b));
    return asked.concat(rest);
  }

  render() {
    if (!this.result) return;
    const { request, response } = this.result;
    const names = this.names();
    const all = names.map((n) => response.values[n]);
    const zmin = quantile(all, 0);
    const pct = Number(this.clip.value);
    const zmax = quantile(all, pct / 100);
    const cols = names.length > 1 ? 2 : 1;
    const rows = Math.ceil(names.length / cols);
    const style = this.style.value;
    const stations = stationsOf(request.model);
    const goal = goalPosition(request);
    const traces = [];
    const layout = baseLayout({
      grid: { rows, columns: cols, pattern: 'independent', xgap: 0.14, ygap: 0.16 },
      coloraxis: {
        cmin: zmin, cmax: zmax, colorscale: 'Viridis',
        colorbar: { title: { text: 'EFE (nats)', side: 'right' }, thickness: 14, len: 0.9 },
      },
      showlegend: false,
      annotations: [],
      margin: { l: 56, r: 16, t: 36, b: 44 },
    });
    names.forEach((name, k) => {
      const ax = k === 0 ? '' : String(k + 1);
      const xa = `x${ax}`;
      const ya = `y${ax}`;
      const z = response.values[name];
      const base = {
        x: response.x, y: response.y, z, transpose: true, coloraxis: 'coloraxis', xaxis: xa, yaxis: ya, name,
        hovertemplate: `${name}<br>x1 %{x:.3f}, x2 %{y:.3f}<br>%{z:.5g}<extra></extra>`,
        meta: { kind: 'landscape', objective: name },
      };
      traces.push(style === 'contour'
        ? {
          // Levels over the shared colour range, so every panel has the same lines.
          ...base, type: 'contour', autocontour: false,
          contours: { coloring: 'heatmap', showlines: true, start: zmin, end: zmax, size: (zmax - zmin) / 20 || 1 },
          line: { width: 0.6, color: 'rgba(255,255,255,0.55)' },
        }
        : { ...base, type: 'heatmap', zsmooth: false });
      if (stations.length) {
        traces.push({
          type: 'scatter', mode: 'markers', xaxis: xa, yaxis: ya, x: stations.map((s) => s[0]), y: stations.map((s) => s[1]),
          marker: { symbol: 'square', size: 9, color: '#ffffff', line: { color: '#1f2328', width: 1.5 } },
          hovertemplate: 'station<extra></extra>', meta: { kind: 'station', objective: name },
        });
      }
      if (goal) {
        traces.push({
          type: 'scatter', mode: 'markers', xaxis: xa, yaxis: ya, x: [goal[0]], y: [goal[1]],
          marker: { symbol: 'star', size: 12, color: '#ffffff', line: { color: '#1f2328', width: 1.5 } },
          hovertemplate: 'goal<extra></extra>', meta: { kind: 'goal', objective: name },
        });
      }
      const m = response.minimizers && response.minimizers[name];
      if (m) {
        traces.push({
          type: 'scatter', mode: 'markers', xaxis: xa, yaxis: ya, x: [m.x], y: [m.y],
          marker: { symbol: 'x-thin', size: 14, color: '#ff2d55', line: { color: '#ff2d55', width: 3 } },
          hovertemplate: `${name} minimiser (%{x:.4g}, %{y:.4g})<br>value ${fmt(m.value, 6)}<extra></extra>`,
          meta: { kind: 'minimizer', objective: name, value: m.value },
        });
      }
      layout[`xaxis${ax}`] = axis('x1', { range: [response.x[0], response.x[response.x.length - 1]], mirror: true, constrain: 'domain' });
      layout[`yaxis${ax}`] = axis('x2', { range: [response.y[0], response.y[response.y.length - 1]], scaleanchor: xa, scaleratio: 1, constrain: 'domain' });
      layout.annotations.push({
        text: `<span style="color:${agentColor(name)}">■</span> <b>${name}</b>`, showarrow: false,
        xref: `${xa} domain`, yref: `${ya} domain`, x: 0, y: 1.0, xanchor: 'left', yanchor: 'bottom', font: { size: 14 },
      });
    });
    draw(this.plot, traces, layout);
    const clipped = pct < 100 ? `values above it are drawn at the top colour; the ${pct}th percentile` : 'the maximum';
    const lines = style === 'contour' ? ` Contour lines every ${fmt((zmax - zmin) / 20, 3)} nats.` : '';
    this.caption.textContent = `Shared colour scale for all ${names.length} panels (Viridis): from ${fmt(zmin, 5)} (the smallest value of any panel) to ${fmt(zmax, 5)} nats (${clipped} of all values). `
      + `Red crosses mark each objective's minimiser; the white square is the station and the white star the goal. Evaluated at S_t from the form, R = ${JSON.stringify(request.model.sensor.R)}.${lines}`;
    this.renderTable(names);
  }

  renderTable(names) {
    const { response } = this.result;
    this.tableBody.textContent = '';
    for (const name of names) {
      const m = (response.minimizers || {})[name];
      let undefinedPoints = 0;
      for (const col of response.values[name]) for (const v of col) if (v === null || !Number.isFinite(v)) undefinedPoints++;
      const tr = document.createElement('tr');
      tr.dataset.objective = name;
      const cells = [name, m ? fmt(m.x, 5) : '—', m ? fmt(m.y, 5) : '—', m ? fmt(m.value, 6) : '—', String(undefinedPoints)];
      cells.forEach((text, i) => {
        const td = document.createElement(i === 0 ? 'th' : 'td');
        if (i === 0) { td.scope = 'row'; const s = document.createElement('span'); s.className = 'swatch'; s.style.background = agentColor(name); td.append(s, ` ${text}`); } else { td.textContent = text; td.className = 'num'; }
        tr.append(td);
      });
      this.tableBody.append(tr);
    }
  }
}
