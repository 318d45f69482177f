// The Accuracy view: how good is each approximation here? POST /v1/moments
// gives, at a chosen belief, every approximation's joint moments of the
// observation beside a seeded Monte Carlo moment-matching reference (with
// standard errors) and each one's error against it; they are shown side by
// side, and the observation's 1-sigma ellipse of each is drawn over the
// reference's. The error map (POST /v1/landscape with "values":
// "kl_to_reference") shows where over the plane each approximation is wrong.

import { api, describeError } from './api.js';
import { approximationColors, swatch } from './colors.js';
import { loadCapabilities } from './capabilities.js';
import { RequestForm, getAt } from './forms.js';
import { ellipsePoints, fmt } from './geometry.js';
import { drawMaps, undefinedPoints } from './maps.js';
import { fitDimensions, goalPosition, modelFields, stationsOf } from './model.js';
import { approximationParamFields } from './objective.js';
import { axis, baseLayout, draw } from './plots.js';
import { paperMomentsRequest } from './presets.js';

export const ACCURACY_PATHS = { model: '/model', mean: '/belief/mean', cov: '/belief/cov' };
const REFERENCE = 'reference';
const REF_COLOR = '#1f2328';

const initialMap = () => ({ x: { min: -1.5, max: 1.5, n: 21 }, y: { min: -1.5, max: 1.5, n: 21 }, reference: { samples: 2000, seed: 1 } });

export class AccuracyView {
  constructor() {
    this.status = document.getElementById('accuracy-status');
    this.mapStatus = document.getElementById('accuracy-map-status');
    this.submit = document.getElementById('accuracy-submit');
    this.mapSubmit = document.getElementById('accuracy-map-submit');
    this.plot = document.getElementById('accuracy-plot');
    this.mapPlot = document.getElementById('accuracy-map');
    this.table = document.getElementById('accuracy-table');
    this.errorTable = document.getElementById('accuracy-error-table');
    this.logScale = document.getElementById('accuracy-map-log');
    this.result = null;
    this.mapResult = null;
    this.submit.disabled = true;
    this.mapSubmit.disabled = true;
    this.ready = loadCapabilities().then((caps) => this.setup(caps)).catch((err) => {
      this.status.textContent = `Could not load the server's capabilities: ${describeError(err)}`;
      throw err;
    });
  }

  setup(caps) {
    this.caps = caps;
    this.colors = approximationColors(caps);
    const colorOf = (n) => this.colors[n] || '#7F7F7F';
    this.colorOf = colorOf;
    const fit = (r) => fitDimensions(r, caps, ACCURACY_PATHS);
    const names = caps.approximations.map((a) => a.name);
    const listed = (r) => (Array.isArray(r.approximations) ? r.approximations : names);
    const labels = (r) => caps.stateLabels(getAt(r, '/model/dynamics'));
    const fields = [
      {
        group: 'Approximations', path: '/approximations', label: 'Approximations to compare', kind: 'checkset', options: names, swatch: (n) => swatch(n, colorOf(n)),
        set: (r, v) => {
          if (v.length === names.length) delete r.approximations; else r.approximations = v;
          // A parameter block of an approximation that is not listed is refused: drop it.
          for (const a of caps.approximations) if (a.parameters_key && !v.includes(a.name)) delete r[a.parameters_key];
        },
        get: (r) => listed(r),
      },
      // A block applies to every listed approximation that takes it.
      ...approximationParamFields(caps, '', (r) => r, 'Approximations').map((f) => {
        const name = caps.approximations.find((a) => f.path.startsWith(`/${a.parameters_key}/`)).name;
        return { ...f, when: (r) => listed(r).includes(name) };
      }),
      { group: 'Belief', path: '/belief/mean', label: (r) => `Mean (${labels(r).join(', ')})`, kind: 'vector' },
      { group: 'Belief', path: '/belief/cov', label: (r) => `Covariance (${labels(r).length} x ${labels(r).length})`, kind: 'matrix' },
      ...modelFields(caps, '/model', fit),
      { group: 'Monte Carlo reference', path: '/reference/samples', label: 'Samples', kind: 'int', optional: true, placeholder: 'server default (capped by --max-moment-samples)' },
      { group: 'Monte Carlo reference', path: '/reference/seed', label: 'Seed', kind: 'int', optional: true, placeholder: 'default 1' },
    ];
    const initial = paperMomentsRequest();
    fit(initial);
    this.form = new RequestForm({
      prefix: 'accuracy',
      container: document.getElementById('accuracy-fields'),
      raw: document.getElementById('accuracy-raw'),
      rawError: document.getElementById('accuracy-raw-error'),
      formError: document.getElementById('accuracy-form-error'),
      fields,
      initial,
    });
    this.mapForm = new RequestForm({
      prefix: 'accuracy-map',
      container: document.getElementById('accuracy-map-fields'),
      raw: document.getElementById('accuracy-map-raw'),
      rawError: document.getElementById('accuracy-map-raw-error'),
      formError: document.getElementById('accuracy-map-form-error'),
      fields: [
        { group: 'Error map grid', path: '/x/min', label: (r) => `${this.posLabels()[0]} from`, kind: 'number' },
        { group: 'Error map grid', path: '/x/max', label: (r) => `${this.posLabels()[0]} to`, kind: 'number' },
        { group: 'Error map grid', path: '/x/n', label: 'points', kind: 'int' },
        { group: 'Error map grid', path: '/y/min', label: (r) => `${this.posLabels()[1]} from`, kind: 'number' },
        { group: 'Error map grid', path: '/y/max', label: (r) => `${this.posLabels()[1]} to`, kind: 'number' },
        { group: 'Error map grid', path: '/y/n', label: 'points', kind: 'int' },
        { group: 'Error map grid', path: '/reference/samples', label: 'Reference samples per point', kind: 'int', optional: true, placeholder: 'default 2000' },
        { group: 'Error map grid', path: '/reference/seed', label: 'Seed', kind: 'int', optional: true, placeholder: 'default 1' },
      ],
      initial: initialMap(),
    });
    document.getElementById('accuracy-form').addEventListener('submit', (ev) => { ev.preventDefault(); this.run(); });
    document.getElementById('accuracy-map-form').addEventListener('submit', (ev) => { ev.preventDefault(); this.runMap(); });
    document.getElementById('accuracy-reset').addEventListener('click', () => { const r = paperMomentsRequest(); fit(r); this.form.set(r); });
    this.logScale.addEventListener('change', () => this.renderMap());
    this.submit.disabled = false;
    this.mapSubmit.disabled = false;
    this.renderEmpty();
  }

  posLabels() {
    const d = this.form ? getAt(this.form.request, '/model/dynamics') : null;
    const labels = this.caps.stateLabels(d);
    const pos = this.caps.layout(d).position;
    return [labels[pos[0]], labels[pos[1]]];
  }

  show() {}

  renderEmpty() {
    draw(this.plot, [], baseLayout({
      annotations: [{ text: 'Press Compare to draw the observation moments', xref: 'paper', yref: 'paper', x: 0.5, y: 0.5, showarrow: false, font: { size: 14, color: '#5f6670' } }],
      xaxis: axis('y1'), yaxis: axis('y2'),
    }));
  }

  async run() {
    const request = this.form.value();
    if (!request) return;
    this.form.clearErrors();
    this.submit.disabled = true;
    this.status.textContent = 'Sampling the reference and computing each approximation…';
    this.status.classList.add('busy');
    const started = performance.now();
    try {
      const response = await api('POST', 'v1/moments', request);
      this.result = { request, response };
      this.status.textContent = `Reference of ${response.reference.samples} samples (seed ${response.reference.seed}); answered in ${(performance.now() - started).toFixed(0)} ms.`;
      this.render();
    } catch (err) {
      this.status.textContent = 'The comparison failed.';
      this.form.showApiError(err);
      if (!err.path) this.form.showFormError(describeError(err));
    } finally {
      this.status.classList.remove('busy');
      this.submit.disabled = false;
    }
  }

  // Rows of the side-by-side table: every entry of the observation mean, the
  // upper triangle of its covariance, the ambiguity.
  render() {
    const { request, response } = this.result;
    const caps = this.caps;
    const outs = caps.outputs(request.model.sensor);
    const ref = response.reference;
    const approxNames = Object.keys(response.approximations);
    const cols = [REFERENCE, ...approxNames];
    const value = (name, f) => {
      if (name === REFERENCE) return f(ref);
      const a = response.approximations[name];
      return a.failure ? null : f(a);
    };
    const rows = [];
    outs.forEach((o, i) => rows.push({ label: `mean ${o.name}`, key: `mean/${i}`, f: (m) => m.mean[i], se: ref.stderr && ref.stderr.mean ? ref.stderr.mean[i] : null }));
    outs.forEach((o, i) => outs.forEach((p, j) => {
      if (j < i) return;
      rows.push({ label: i === j ? `var ${o.name}` : `cov ${o.name}, ${p.name}`, key: `cov/${i}/${j}`, f: (m) => m.cov[i][j], se: ref.stderr && ref.stderr.cov ? ref.stderr.cov[i][j] : null });
    }));
    rows.push({ label: 'ambiguity (nats)', key: 'ambiguity', f: (m) => m.ambiguity, se: null });
    const thead = this.table.querySelector('thead');
    const tbody = this.table.querySelector('tbody');
    thead.textContent = '';
    tbody.textContent = '';
    const hr = document.createElement('tr');
    const corner = document.createElement('th');
    corner.scope = 'col';
    corner.textContent = 'moment';
    hr.append(corner);
    for (const c of cols) {
      const th = document.createElement('th');
      th.scope = 'col';
      th.className = 'num';
      if (c === REFERENCE) th.textContent = 'reference ± s.e.'; else th.append(swatch(c, this.colorOf(c)), ` ${c}`);
      hr.append(th);
    }
    thead.append(hr);
    for (const row of rows) {
      const tr = document.createElement('tr');
      tr.dataset.moment = row.key;
      const th = document.createElement('th');
      th.scope = 'row';
      th.textContent = row.label;
      tr.append(th);
      for (const c of cols) {
        const td = document.createElement('td');
        td.className = 'num';
        td.dataset.column = c;
        const v = value(c, row.f);
        if (typeof v === 'number') td.dataset.value = String(v);
        td.textContent = c === REFERENCE && typeof row.se === 'number' ? `${fmt(v, 5)} ± ${fmt(row.se, 2)}` : fmt(v, 5);
        tr.append(td);
      }
      tbody.append(tr);
    }
    // Errors against the reference, one row per approximation.
    const eh = this.errorTable.querySelector('thead');
    const eb = this.errorTable.querySelector('tbody');
    eh.textContent = '';
    eb.textContent = '';
    // KL on p(y), then the largest absolute error of each moment.
    const keys = [['kl', 'KL(ref ‖ approx)'], ['mean', 'mean'], ['cov', 'cov'], ['cross_cov', 'cross-cov'], ['conditional_cov', 'conditional cov'], ['ambiguity', 'ambiguity']];
    const er = document.createElement('tr');
    for (const [k, text] of [['', 'Approximation'], ...keys]) {
      const th = document.createElement('th');
      th.scope = 'col';
      if (k) th.className = 'num';
      th.textContent = text;
      er.append(th);
    }
    eh.append(er);
    for (const name of approxNames) {
      const a = response.approximations[name];
      const tr = document.createElement('tr');
      tr.dataset.approximation = name;
      const th = document.createElement('th');
      th.scope = 'row';
      th.append(swatch(name, this.colorOf(name)), ` ${name}`);
      tr.append(th);
      if (a.failure) {
        const td = document.createElement('td');
        td.colSpan = keys.length;
        td.textContent = `not defined here: ${a.failure.message} (${a.failure.code})`;
        tr.append(td);
      } else {
        for (const [k] of keys) {
          const td = document.createElement('td');
          td.className = 'num';
          td.dataset.metric = k;
          td.dataset.value = String(a.error[k]);
          td.textContent = fmt(a.error[k], 4);
          tr.append(td);
        }
      }
      eb.append(tr);
    }
    this.renderEllipses(outs);
  }

  // The observation's 1-sigma ellipse (two outputs) or density (one) of
  // each approximation over the reference's.
  renderEllipses(outs) {
    const { response } = this.result;
    const ref = response.reference;
    const traces = [];
    const entries = [[REFERENCE, ref], ...Object.entries(response.approximations).filter(([, a]) => !a.failure)];
    if (outs.length >= 2) {
      for (const [name, m] of entries) {
        const color = name === REFERENCE ? REF_COLOR : this.colorOf(name);
        const e = ellipsePoints([m.mean[0], m.mean[1]], [[m.cov[0][0], m.cov[0][1]], [m.cov[1][0], m.cov[1][1]]]);
        traces.push({
          type: 'scatter', mode: 'lines', name, x: e.x, y: e.y,
          line: { color, width: name === REFERENCE ? 3 : 2, dash: name === REFERENCE ? 'solid' : 'dash' }, hoverinfo: 'skip',
          meta: { kind: 'moment-ellipse', approximation: name },
        });
        traces.push({
          type: 'scatter', mode: 'markers', name: `${name} mean`, showlegend: false, x: [m.mean[0]], y: [m.mean[1]],
          marker: { color, size: 8, symbol: name === REFERENCE ? 'x' : 'circle' },
          hovertemplate: `${name} mean (%{x:.5g}, %{y:.5g})<extra></extra>`, meta: { kind: 'moment-mean', approximation: name },
        });
      }
      draw(this.plot, traces, baseLayout({
        title: { text: `Observation moments: 1-sigma of (${outs[0].name}, ${outs[1].name})`, x: 0.02, font: { size: 14 } },
        xaxis: axis(outs[0].name), yaxis: axis(outs[1].name),
        legend: { orientation: 'v', x: 1.01, y: 1, xanchor: 'left' },
      }));
    } else {
      const sds = entries.map(([, m]) => Math.sqrt(m.cov[0][0]));
      const lo = Math.min(...entries.map(([, m], k) => m.mean[0] - 4 * sds[k]));
      const hi = Math.max(...entries.map(([, m], k) => m.mean[0] + 4 * sds[k]));
      const xs = Array.from({ length: 201 }, (_, i) => lo + ((hi - lo) * i) / 200);
      entries.forEach(([name, m], k) => {
        const s = sds[k];
        traces.push({
          type: 'scatter', mode: 'lines', name, x: xs, y: xs.map((x) => Math.exp(-0.5 * ((x - m.mean[0]) / s) ** 2) / (s * Math.sqrt(2 * Math.PI))),
          line: { color: name === REFERENCE ? REF_COLOR : this.colorOf(name), width: name === REFERENCE ? 3 : 2, dash: name === REFERENCE ? 'solid' : 'dash' },
          meta: { kind: 'moment-density', approximation: name },
        });
      });
      draw(this.plot, traces, baseLayout({
        title: { text: `Observation moments: the Gaussian of ${outs[0] ? outs[0].name : 'y'}`, x: 0.02, font: { size: 14 } },
        xaxis: axis(outs[0] ? outs[0].name : 'y'), yaxis: axis('density'),
        legend: { orientation: 'v', x: 1.01, y: 1, xanchor: 'left' },
      }));
    }
  }

  // ---- the error map ----
  mapRequest() {
    const r = this.form.value();
    const m = this.mapForm.value();
    if (!r || !m) return null;
    const names = Array.isArray(r.approximations) ? r.approximations : this.caps.approximations.map((a) => a.name);
    const objectives = names.map((name) => {
      const o = { name, approximation: name };
      const a = this.caps.approximation(name);
      if (a && a.parameters_key && r[a.parameters_key]) o[a.parameters_key] = r[a.parameters_key];
      return o;
    });
    const out = { model: r.model, cov: r.belief.cov, base_state: r.belief.mean, x: m.x, y: m.y, values: 'kl_to_reference', objectives };
    if (m.reference) out.reference = m.reference;
    return out;
  }

  async runMap() {
    const request = this.mapRequest();
    if (!request) return;
    this.mapForm.clearErrors();
    this.mapSubmit.disabled = true;
    this.mapStatus.textContent = 'Sampling the reference at every grid point…';
    this.mapStatus.classList.add('busy');
    const started = performance.now();
    try {
      const response = await api('POST', 'v1/landscape', request);
      this.mapResult = { request, response };
      this.mapPlot.closest('figure').hidden = false;
      const n = response.x.length * response.y.length;
      this.mapStatus.textContent = `${Object.keys(response.values).length} approximations over ${n} points in ${(performance.now() - started).toFixed(0)} ms.`;
      this.renderMap();
    } catch (err) {
      this.mapStatus.textContent = 'The error map failed.';
      // Errors in the model or belief belong to the upper form.
      if (err.path && /^\/(model|cov|base_state|objectives)/.test(err.path)) {
        const p = err.path.replace(/^\/cov/, '/belief/cov').replace(/^\/base_state/, '/belief/mean');
        this.form.showApiError({ ...err, message: err.message, path: p });
      } else {
        this.mapForm.showApiError(err);
      }
      if (!err.path) this.mapForm.showFormError(describeError(err));
    } finally {
      this.mapStatus.classList.remove('busy');
      this.mapSubmit.disabled = false;
    }
  }

  renderMap() {
    if (!this.mapResult) return;
    const { request, response } = this.mapResult;
    const names = request.objectives.map((o) => o.name).filter((n) => response.values[n]);
    const caps = this.caps;
    const labels = caps.stateLabels(request.model.dynamics);
    const pos = caps.layout(request.model.dynamics).position;
    const log = this.logScale.checked;
    const { zmin, zmax } = drawMaps(this.mapPlot, {
      names, values: response.values, x: response.x, y: response.y, stations: stationsOf(caps, request.model),
      goal: goalPosition(caps, request, request.model), colorTitle: log ? 'log10 KL (nats)' : 'KL (nats)', clipPct: 95,
      labels: [labels[pos[0]], labels[pos[1]]], colorscale: 'YlOrRd', reversescale: true, ygap: 0.2, height: 80 + 300 * Math.ceil(names.length / 2), kind: 'error-map', log, colorOf: this.colorOf,
    });
    const bad = names.map((n) => `${n}: ${undefinedPoints(response.values[n])}`).join(', ');
    document.getElementById('accuracy-map-caption').textContent = `KL(reference ‖ approximation) of p(y) at the belief N(point, S) with S from the form, the velocity part from its mean; `
      + `${response.reference ? '' : ''}shared colour scale ${log ? '(log10) ' : ''}from ${fmt(zmin, 4)} to ${fmt(zmax, 4)} (the 95th percentile of all values; above it the top colour). `
      + `White squares are the stations. Points where an approximation is not defined (left blank): ${bad}.`;
  }
}
