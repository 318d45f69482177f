// The parts of a request that describe the robot and its sensor, as form
// fields built from GET /v1/capabilities: the dynamics (a preset with its
// parameters, or the matrices A, B, Q), the sensor (each type's own
// parameters, and nothing else), R sized to the sensor's outputs, and the
// belief, goal and control bounds sized to the state and control dimensions.
// A change of sensor, station count or dynamics rewrites the request so that
// every dimension fits again (fitDimensions).

import { getAt, setAt, deleteAt } from './forms.js';
import { schemaDefault } from './capabilities.js';

// ---- small array helpers ----
export const eye = (n, s = 1) => Array.from({ length: n }, (_, i) => Array.from({ length: n }, (_, j) => (i === j ? s : 0)));

export function resizeVector(v, n, fill = 0) {
  const a = Array.isArray(v) ? v : [];
  if (a.length === n) return a;
  return Array.from({ length: n }, (_, i) => (i < a.length && typeof a[i] === 'number' ? a[i] : (typeof fill === 'function' ? fill(i) : fill)));
}

// A square matrix of size n keeping the top-left block of `old`; new
// diagonal entries repeat old's last diagonal entry (or `fallback`).
export function resizeSquare(old, n, fallback) {
  const ok = Array.isArray(old) && old.every((r) => Array.isArray(r));
  if (ok && old.length === n && old.every((r) => r.length === n)) return old;
  const m = ok ? old.length : 0;
  const last = m > 0 && typeof old[m - 1][m - 1] === 'number' ? old[m - 1][m - 1] : fallback;
  return Array.from({ length: n }, (_, i) => Array.from({ length: n }, (_, j) => {
    if (i < m && j < m && typeof old[i][j] === 'number') return old[i][j];
    return i === j ? last : 0;
  }));
}

// Per-station outputs repeat: a new station's block of R copies the first
// station's block.
function resizeStationBlocks(old, n, per, fallback) {
  const ok = Array.isArray(old) && old.every((r) => Array.isArray(r)) && old.length >= per;
  if (!ok || per <= 0) return resizeSquare(old, n, fallback);
  if (old.length === n && old.every((r) => r.length === n)) return old;
  return Array.from({ length: n }, (_, i) => Array.from({ length: n }, (_, j) => {
    if (i < old.length && j < old.length && typeof old[i][j] === 'number') return old[i][j];
    if (Math.floor(i / per) !== Math.floor(j / per)) return 0;
    const v = old[i % per] && old[i % per][j % per];
    return typeof v === 'number' ? v : (i === j ? fallback : 0);
  }));
}

// ---- where things are in the plane ----
export function stationsOf(caps, model) {
  const s = model && model.sensor;
  if (!caps || !s) return [];
  return caps.stationList(s).filter((p) => p.length >= 2).map((p) => [p[0], p[1]]);
}

// The goal's planar position: the server's goal_position when it is given
// (a run's normalised config), else the position components of goal.state.
export function goalPosition(caps, request, model) {
  const goal = request && request.goal;
  if (Array.isArray(request && request.goal_position)) return request.goal_position.slice(0, 2);
  if (!goal || !Array.isArray(goal.state)) return null;
  const pos = caps ? caps.layout(model && model.dynamics).position : [0, 1];
  const p = pos.slice(0, 2).map((i) => goal.state[i]);
  return p.every((v) => typeof v === 'number') ? p : null;
}

export function positionOf(caps, model, x) {
  const pos = caps ? caps.layout(model && model.dynamics).position : [0, 1];
  return [x[pos[0]], x[pos[1]]];
}

// ---- fitting every dimension to the model ----
// paths: where the request keeps each part ({model, mean, cov, goal,
// bounds, landscapeCov, base}); absent parts are left alone.
export function fitDimensions(request, caps, paths) {
  const model = getAt(request, paths.model);
  if (!model) return;
  const layout = caps.layout(model.dynamics);
  const dx = layout.dim;
  const du = layout.controlDim;
  const sensor = model.sensor;
  if (sensor) {
    const dy = caps.outputDim(sensor);
    const t = caps.sensor(sensor.type);
    const per = t && t.output ? t.output.names.length : 1;
    if (dy > 0) sensor.R = resizeStationBlocks(sensor.R, dy, per, 1e-4);
    if (paths.goal) {
      const goal = getAt(request, paths.goal);
      if (goal) {
        if (Array.isArray(goal.mean) && goal.mean.length !== dy) {
          // An observation-space goal of another sensor: say it as a state.
          delete goal.mean;
          goal.state = Array.from({ length: dx }, () => 0);
        }
        if (Array.isArray(goal.state)) goal.state = resizeVector(goal.state, dx);
        if (dy > 0) goal.cov = resizeStationBlocks(goal.cov, dy, per, 0.5);
      }
    }
  }
  if (paths.mean && getAt(request, paths.mean) !== undefined) setAt(request, paths.mean, resizeVector(getAt(request, paths.mean), dx));
  if (paths.cov && getAt(request, paths.cov) !== undefined) setAt(request, paths.cov, resizeSquare(getAt(request, paths.cov), dx, 0.5));
  if (paths.landscapeCov && getAt(request, paths.landscapeCov) !== undefined) setAt(request, paths.landscapeCov, resizeSquare(getAt(request, paths.landscapeCov), dx, 1));
  if (paths.base && getAt(request, paths.base) !== undefined) setAt(request, paths.base, resizeVector(getAt(request, paths.base), dx));
  if (paths.initial && getAt(request, paths.initial) !== undefined) setAt(request, paths.initial, resizeVector(getAt(request, paths.initial), dx));
  if (paths.bounds) {
    const b = getAt(request, paths.bounds);
    if (b && typeof b === 'object') {
      if (Array.isArray(b.lower)) b.lower = resizeVector(b.lower, du, -1);
      if (Array.isArray(b.upper)) b.upper = resizeVector(b.upper, du, 1);
    }
  }
}

// A sensor object of type `name` that keeps what it can of `old`: the
// parameters both types have (with the right sizes), the stations, and
// min_range; everything the new type does not take is dropped.
export function switchSensor(caps, old, name, dynamics) {
  const t = caps.sensor(name);
  const s = { type: name };
  if (!t) return { ...old, type: name };
  const oldStations = old ? caps.stationList(old) : [];
  const layout = caps.layout(dynamics);
  for (const p of t.parameters) {
    const prev = old ? old[p.name] : undefined;
    const sch = p.schema || {};
    if (p.kind === 'point') {
      const dim = sch.minItems || 2;
      const base = Array.isArray(prev) && prev.length === dim ? prev : (oldStations[0] || schemaDefault(p) || []);
      if (p.required || Array.isArray(prev) || oldStations.length) s[p.name] = resizeVector(base, dim);
    } else if (p.kind === 'points') {
      const dim = (sch.items && sch.items.minItems) || 2;
      const list = Array.isArray(prev) ? prev : (oldStations.length ? oldStations : [[0, 0]]);
      s[p.name] = list.map((q) => resizeVector(q, dim));
    } else if (prev !== undefined && p.kind !== 'indices') {
      s[p.name] = prev;
    } else if (p.required && schemaDefault(p) !== undefined) {
      s[p.name] = structuredClone(schemaDefault(p));
    }
  }
  for (const g of t.reads || []) {
    const prev = old ? old[g.parameter] : undefined;
    if (Array.isArray(prev) && prev.length === g.dim && prev.every((i) => i < layout.dim)) s[g.parameter] = prev;
  }
  s.R = old && old.R;
  if (t.min_range && old && old.min_range !== undefined) s.min_range = old.min_range;
  return s;
}

// The dynamics choice: a preset's name or "matrices".
export const MATRICES = 'matrices';

export function switchDynamics(caps, old, choice) {
  if (choice === MATRICES) {
    if (old && old.preset === undefined) return old;
    const p = caps.preset(old && old.preset) || caps.presets[0];
    // The preset's A, B, Q as the server expands them (at its default dt
    // and sigma, which capabilities reports).
    return structuredClone(p.expanded);
  }
  const d = { preset: choice, ...caps.presetDefaults(choice) };
  if (old && typeof old.dt === 'number') d.dt = old.dt;
  if (old && Array.isArray(old.sigma) && Array.isArray(d.sigma) && old.sigma.length === d.sigma.length) d.sigma = old.sigma;
  return d;
}

// ---- the form fields of a model at `base` (e.g. "/model") ----
function paramField(caps, base, p, typesWith) {
  const path = `${base}/sensor/${p.name}`;
  const sensorType = (r) => { const s = getAt(r, `${base}/sensor`); return s && s.type; };
  const when = (r) => typesWith.has(sensorType(r));
  const label = (r) => {
    const t = caps.sensor(sensorType(r));
    const q = t && (t.parameters.find((x) => x.name === p.name) || (t.reads || []).find((x) => x.parameter === p.name));
    return `${p.name.replace(/_/g, ' ')}${q && q.description ? `: ${q.description}` : ''}`;
  };
  const optional = !p.required;
  const def = schemaDefault(p);
  const placeholder = def !== undefined ? `default ${JSON.stringify(def)}` : 'server default';
  switch (p.kind) {
    case 'number': return { path, label, kind: 'number', optional, placeholder, when };
    case 'integer': return { path, label, kind: 'int', optional, placeholder, when };
    case 'boolean': return { path, label, kind: 'checkbox', defaultValue: Boolean(def), when };
    case 'choice': return { path, label, kind: 'select', options: (p.schema && p.schema.enum) || [], defaultValue: def, when };
    case 'points': return { path, label, kind: 'matrix', rows: 3, when, stations: true };
    case 'indices': return { path, label, kind: 'vector', optional: true, placeholder: 'the preset\'s layout', when };
    default: return { path, label, kind: 'vector', optional, placeholder, when, stations: p.kind === 'point' };
  }
}

export function modelFields(caps, base, fit, { dynamics = true } = {}) {
  const fields = [];
  const dyn = `${base}/dynamics`;
  const hasPreset = (r) => { const d = getAt(r, dyn); return Boolean(d && d.preset !== undefined); };
  if (dynamics) {
    fields.push({
      group: 'Dynamics', path: `${dyn}#choice`, aliases: [`${dyn}/preset`], label: 'Dynamics', kind: 'select',
      options: [...caps.presets.map((p) => [p.name, `${p.name}: ${p.description}`]), [MATRICES, 'matrices A, B, Q']],
      get: (r) => (hasPreset(r) ? getAt(r, `${dyn}/preset`) : MATRICES),
      set: (r, v) => { setAt(r, dyn, switchDynamics(caps, getAt(r, dyn), v)); fit(r); },
      help: (r) => {
        const d = getAt(r, dyn);
        if (!hasPreset(r)) return 'x_{t+1} = A x_t + B u_t + w_t, w_t ~ N(0, Q).';
        const l = caps.layout(d);
        return `State [${caps.stateLabels(d).join(', ')}], ${l.controlDim} controls.`;
      },
    });
    const presetParam = (name) => {
      const p = caps.presets.map((q) => q.parameters.find((x) => x.name === name)).find(Boolean);
      return p;
    };
    const dtP = presetParam('dt');
    fields.push({ group: 'Dynamics', path: `${dyn}/dt`, label: 'Time step dt', kind: 'number', optional: true, placeholder: dtP ? `default ${schemaDefault(dtP)}` : 'server default', when: hasPreset });
    fields.push({ group: 'Dynamics', path: `${dyn}/sigma`, label: 'Process noise sigma (per axis)', kind: 'vector', optional: true, placeholder: 'server default', when: hasPreset });
    fields.push({ group: 'Dynamics', path: `${dyn}/A`, label: 'A (state transition)', kind: 'matrix', when: (r) => !hasPreset(r), onSet: fit });
    fields.push({ group: 'Dynamics', path: `${dyn}/B`, label: 'B (control input)', kind: 'matrix', when: (r) => !hasPreset(r), onSet: fit });
    fields.push({ group: 'Dynamics', path: `${dyn}/Q`, label: 'Q (process noise covariance)', kind: 'matrix', when: (r) => !hasPreset(r) });
  }
  const sen = `${base}/sensor`;
  fields.push({
    group: 'Sensor', path: `${sen}/type`, label: 'Sensor', kind: 'select',
    options: caps.sensors.map((s) => [s.name, `${s.name}: ${s.description}`]),
    set: (r, v) => { setAt(r, sen, switchSensor(caps, getAt(r, sen), v, getAt(r, dyn))); fit(r); },
    help: (r) => {
      const s = getAt(r, sen);
      const out = caps.outputs(s);
      return out.length ? `y = [${out.map((o) => `${o.name}${o.angle ? ' (angle)' : ''}`).join(', ')}], D_y = ${out.length}.` : '';
    },
  });
  // One field per parameter name any sensor has, shown for the types that have it.
  const seen = new Map();
  for (const t of caps.sensors) {
    for (const p of t.parameters) {
      if (!seen.has(p.name)) seen.set(p.name, { p, types: new Set() });
      seen.get(p.name).types.add(t.name);
    }
    for (const g of t.reads || []) {
      const p = { name: g.parameter, kind: 'indices', required: false, description: g.description };
      if (!seen.has(p.name)) seen.set(p.name, { p, types: new Set() });
      seen.get(p.name).types.add(t.name);
    }
  }
  const ordered = [...seen.values()].sort((a, b) => (a.p.kind === 'indices') - (b.p.kind === 'indices'));
  for (const { p, types } of ordered) {
    const f = paramField(caps, base, p, types);
    f.group = 'Sensor';
    if (f.stations) f.onSet = fit;
    fields.push(f);
  }
  const withMinRange = new Set(caps.sensors.filter((s) => s.min_range).map((s) => s.name));
  fields.push({
    group: 'Sensor', path: `${sen}/min_range`, label: 'min_range (no derivatives closer than this to a station)', kind: 'number', optional: true,
    when: (r) => { const s = getAt(r, sen); return Boolean(s && withMinRange.has(s.type)); },
  });
  fields.push({
    group: 'Sensor', path: `${sen}/R`, label: (r) => `R (measurement noise covariance, ${caps.outputDim(getAt(r, sen))} x ${caps.outputDim(getAt(r, sen))})`, kind: 'matrix', rows: 3,
  });
  return fields;
}

// The default request members for a fresh model of `caps`' first preset.
export function defaultModel(caps) {
  const preset = caps.presets.find((p) => p.name === 'double_integrator_2d') || caps.presets[0];
  const sensorName = caps.sensors.some((s) => s.name === 'range_bearing') ? 'range_bearing' : caps.sensors[0].name;
  const dynamics = { preset: preset.name, ...caps.presetDefaults(preset.name) };
  const sensor = switchSensor(caps, null, sensorName, dynamics);
  const dy = caps.outputDim(sensor);
  sensor.R = eye(dy, 1e-4);
  return { dynamics, sensor };
}

export { deleteAt };
