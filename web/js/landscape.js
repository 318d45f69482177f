// The Landscape view: the paper's Figure 2. POST /v1/landscape evaluates each
// objective over a grid of positions at a fixed state covariance; the panels
// share one colour scale (stated under the plot) and mark their minimisers.
// The objectives offered are the agents of GET /v1/capabilities that have an
// approximation (MPC has no risk or ambiguity to map).

import { api, describeError } from './api.js';
import { AGENT_ORDER, agentColor, swatch } from './colors.js';
import { loadCapabilities } from './capabilities.js';
import { RequestForm, getAt } from './forms.js';
import { fmt } from './geometry.js';
import { drawMaps, undefinedPoints } from './maps.js';
import { fitDimensions, goalPosition, modelFields, stationsOf } from './model.js';
import { apiDefault } from './objective.js';
import { paperLandscapeRequest } from './presets.js';
import { placeInto, placementTargets } from './plan.js';
import { Placer } from './scenario.js';

const objectiveName = (o) => (typeof o === 'string' ? o : (o && (o.name || o.agent)) || 'objective');

// Objectives are sent as names ("EFE2") or, when angles are not wrapped as
// the API does by default, as {"agent": "EFE2", "wrap_angles": false}; the
// values come back keyed by name.
const objectiveList = (r) => (Array.isArray(r.objectives) ? r.objectives : []);
const isPlain = (r) => objectiveList(r).some((o) => o && typeof o === 'object' && o.wrap_angles === false);
const withWrap = (names, plain) => names.map((n) => (plain ? { agent: n, wrap_angles: false } : n));

export const LANDSCAPE_PATHS = { model: '/model', goal: '/goal', landscapeCov: '/cov', base: '/base_state' };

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
    this.submit.disabled = true;
    this.ready = loadCapabilities().then((caps) => this.setup(caps)).catch((err) => {
      this.status.textContent = `Could not load the server's capabilities: ${describeError(err)}`;
      throw err;
    });
  }

  setup(caps) {
    this.caps = caps;
    const fit = (r) => fitDimensions(r, caps, LANDSCAPE_PATHS);
    const mappable = caps.agents.filter((a) => a.objective && a.objective.approximation !== undefined).map((a) => a.name);
    const wrapDefault = apiDefault(caps, 'ObjectiveExplicit', 'wrap_angles', true);
    const labels = (r) => caps.stateLabels(getAt(r, '/model/dynamics'));
    const hasMean = (r) => Boolean(r.goal && r.goal.mean !== undefined);
    const fields = [
      {
        group: 'Objectives', path: '/objectives', label: 'Objectives to evaluate', kind: 'checkset', options: mappable, swatch,
        set: (r, names) => { r.objectives = withWrap(names, isPlain(r)); },
      },
      {
        group: 'Objectives', path: '/objectives#wrap_angles', label: 'Wrap angle differences into (-pi, pi]', kind: 'checkbox',
        help: `The API's default is ${wrapDefault ? 'on' : 'off'}; off treats angles as plain numbers, as the paper does.`,
        get: (r) => !isPlain(r),
        set: (r, wrap) => { r.objectives = withWrap(objectiveList(r).map(objectiveName), !wrap); },
      },
      { group: 'State covariance', path: '/cov', label: (r) => `S_t at every grid point (${labels(r).length} x ${labels(r).length})`, kind: 'matrix' },
      { group: 'State covariance', path: '/base_state', label: (r) => `Base state (${labels(r).join(', ')}; the grid replaces the position)`, kind: 'vector', optional: true, placeholder: 'zeros' },
      { group: 'Grid', path: '/x/min', label: 'first position axis from', kind: 'number' },
      { group: 'Grid', path: '/x/max', label: 'first position axis to', kind: 'number' },
      { group: 'Grid', path: '/x/n', label: 'points along it', kind: 'int' },
      { group: 'Grid', path: '/y/min', label: 'second position axis from', kind: 'number' },
      { group: 'Grid', path: '/y/max', label: 'second position axis to', kind: 'number' },
      { group: 'Grid', path: '/y/n', label: 'points along it', kind: 'int' },
      ...modelFields(caps, '/model', fit),
      { group: 'Goal prior', path: '/goal/state', label: (r) => `Goal state x* (${labels(r).join(', ')})`, kind: 'vector', when: (r) => !hasMean(r) },
      { group: 'Goal prior', path: '/goal/mean', label: 'Goal mean (observation space)', kind: 'vector', when: hasMean },
      { group: 'Goal prior', path: '/goal/cov', label: (r) => `Goal covariance S* (${caps.outputDim(r.model.sensor)} x ${caps.outputDim(r.model.sensor)})`, kind: 'matrix', rows: 3 },
    ];
    const initial = paperLandscapeRequest();
    fit(initial);
    this.form = new RequestForm({
      prefix: 'landscape',
      container: document.getElementById('landscape-fields'),
      raw: document.getElementById('landscape-raw'),
      rawError: document.getElementById('landscape-raw-error'),
      formError: document.getElementById('landscape-form-error'),
      fields,
      initial,
      onChange: () => { this.placer.fill(); this.render(); },
    });
    this.placer = new Placer({
      plot: this.plot,
      select: document.getElementById('landscape-place'),
      targets: () => placementTargets(caps, this.form.request, { start: false }),
      place: (id, p, { final }) => {
        const now = placeInto(caps, this.form.request, id, p, { fit, starts: [] });
        this.form.refresh();
        if (final) this.form.onChange(this.form.request); else this.render();
        return now;
      },
      onMode: () => this.render(),
      widen: false,
    });
    document.getElementById('landscape-form').addEventListener('submit', (ev) => { ev.preventDefault(); this.run(); });
    document.getElementById('landscape-reset').addEventListener('click', () => { const r = paperLandscapeRequest(); fit(r); this.form.set(r); });
    this.style.addEventListener('change', () => this.render());
    this.clip.addEventListener('change', () => this.render());
    this.submit.disabled = false;
  }

  show() {}

  async run() {
    const request = this.form.value();
    if (!request) return;
    this.form.clearErrors();
    this.submit.disabled = true;
    this.status.textContent = 'Evaluating the grid…';
    this.status.classList.add('busy');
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
      this.status.classList.remove('busy');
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
    if (!this.result || !this.form) return;
    const caps = this.caps;
    const { request, response } = this.result;
    const names = this.names();
    const pct = Number(this.clip.value);
    const style = this.style.value;
    // Markers of the form's set-up, which placement on the plot edits.
    const shownReq = this.form.request;
    const stations = stationsOf(caps, shownReq.model);
    const goal = goalPosition(caps, shownReq, shownReq.model);
    const labels = caps.stateLabels(request.model.dynamics);
    const pos = caps.layout(request.model.dynamics).position;
    const { zmin, zmax } = drawMaps(this.plot, {
      names, values: response.values, x: response.x, y: response.y, stations, goal, minimizers: response.minimizers,
      colorTitle: 'EFE (nats)', clipPct: pct, style, labels: [labels[pos[0]], labels[pos[1]]], placing: this.placer.active(),
    });
    const clipped = pct < 100 ? `values above it are drawn at the top colour; the ${pct}th percentile` : 'the maximum';
    const lines = style === 'contour' ? ` Contour lines every ${fmt((zmax - zmin) / 20, 3)} nats.` : '';
    const changed = JSON.stringify({ m: shownReq.model, g: shownReq.goal }) !== JSON.stringify({ m: request.model, g: request.goal })
      ? ' The markers show the form\'s set-up, which has changed since: press Draw landscape to evaluate it.' : '';
    this.caption.textContent = `Shared colour scale for all ${names.length} panels (Viridis): from ${fmt(zmin, 5)} (the smallest value of any panel) to ${fmt(zmax, 5)} nats (${clipped} of all values). `
      + `Red crosses mark each objective's minimiser; white squares are the stations and the white star the goal. Evaluated at S_t from the form, R = ${JSON.stringify(request.model.sensor.R)}.${lines}${changed}`;
    this.renderTable(names);
  }

  renderTable(names) {
    const { response } = this.result;
    this.tableBody.textContent = '';
    for (const name of names) {
      const m = (response.minimizers || {})[name];
      const tr = document.createElement('tr');
      tr.dataset.objective = name;
      const cells = [name, m ? fmt(m.x, 5) : '—', m ? fmt(m.y, 5) : '—', m ? fmt(m.value, 6) : '—', String(undefinedPoints(response.values[name]))];
      cells.forEach((text, i) => {
        const td = document.createElement(i === 0 ? 'th' : 'td');
        if (i === 0) { td.scope = 'row'; const s = document.createElement('span'); s.className = 'swatch'; s.style.background = agentColor(name); td.append(s, ` ${text}`); } else { td.textContent = text; td.className = 'num'; }
        tr.append(td);
      });
      this.tableBody.append(tr);
    }
  }
}
