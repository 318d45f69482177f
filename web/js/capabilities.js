// What the server can do, from the server: GET /v1/capabilities (sensors,
// dynamics presets, approximations, agents, solver algorithms and
// strategies, each with its parameters and defaults) and the run presets of
// the OpenAPI document (GET /v1/openapi.json, RunRequest.preset). Nothing in
// web/ lists these names; every form is built from what is loaded here.

import { api } from './api.js';

let loading = null;

// Loads both documents once; resolves to a Capabilities object.
export function loadCapabilities() {
  if (!loading) {
    loading = Promise.all([api('GET', 'v1/capabilities'), api('GET', 'v1/openapi.json')])
      .then(([caps, doc]) => new Capabilities(caps, doc));
    loading.catch(() => { loading = null; });
  }
  return loading;
}

// A server without capabilities' "output" block: the same from the
// "outputs" text ("range_1, bearing_1 (angle), ..., range_n, bearing_n (angle)").
function outputFromText(t) {
  const perStation = (t.parameters || []).some((p) => p.kind === 'points');
  const words = String(t.outputs || '').split(', ');
  const cut = words.indexOf('...');
  const one = cut >= 0 ? words.slice(0, cut) : words;
  return {
    names: one.map((w) => w.replace(' (angle)', '').replace(perStation ? /_1$/ : /$^/, '')),
    angles: one.map((w) => w.includes('(angle)')),
    per_station: perStation,
  };
}

const schemaDefault = (p) => (p && p.schema && p.schema.default !== undefined ? p.schema.default : undefined);

export class Capabilities {
  constructor(raw, openapi) {
    this.raw = raw;
    this.sensors = raw.sensors || [];
    this.presets = raw.dynamics_presets || [];
    this.approximations = raw.approximations || [];
    this.agents = raw.agents || [];
    this.algorithms = raw.algorithms || [];
    this.strategies = raw.strategies || [];
    const schemas = (openapi && openapi.components && openapi.components.schemas) || {};
    const runPreset = schemas.RunRequest && schemas.RunRequest.properties && schemas.RunRequest.properties.preset;
    this.runPresets = (runPreset && runPreset.enum) || [];
    this.runPresetText = (runPreset && runPreset.description) || '';
    this.schemas = schemas;
  }

  sensor(name) { return this.sensors.find((s) => s.name === name) || null; }
  preset(name) { return this.presets.find((p) => p.name === name) || null; }
  approximation(name) { return this.approximations.find((a) => a.name === name) || null; }
  agent(name) { return this.agents.find((a) => a.name === name) || null; }

  // The description a run preset has in the OpenAPI document ("kouw2024:
  // the paper's experiment ...; mpc_example: ..."), per name.
  runPresetDescription(name) {
    const re = new RegExp(`${name}:\\s*([^;]*)`);
    const m = re.exec(this.runPresetText);
    return m ? m[1].trim() : '';
  }

  // ---- sensors ----
  // The outputs of a sensor object: [{name, angle}] in the order of y.
  outputs(sensor) {
    const t = sensor && this.sensor(sensor.type);
    if (!t) return [];
    const { names, angles, per_station: perStation } = t.output || outputFromText(t);
    if (!perStation) return names.map((n, i) => ({ name: n, angle: Boolean(angles[i]) }));
    const list = this.stationList(sensor);
    const out = [];
    list.forEach((_, k) => names.forEach((n, i) => out.push({ name: `${n}_${k + 1}`, angle: Boolean(angles[i]) })));
    return out;
  }

  outputDim(sensor) { return this.outputs(sensor).length; }

  // The parameter of a sensor type that holds its stations: a point
  // ("station") or a list of points ("stations").
  stationParam(typeName) {
    const t = this.sensor(typeName);
    if (!t) return null;
    return t.parameters.find((p) => p.kind === 'points') || t.parameters.find((p) => p.kind === 'point') || null;
  }

  stationList(sensor) {
    const p = sensor && this.stationParam(sensor.type);
    if (!p) return [];
    const v = sensor[p.name];
    if (p.kind === 'points') return Array.isArray(v) ? v.filter((s) => Array.isArray(s)) : [];
    return Array.isArray(v) ? [v] : [];
  }

  // ---- dynamics ----
  // {dim, position, velocity, controlDim} of a dynamics object: from the
  // preset, or from the matrices (positions unknown: the first two).
  layout(dynamics) {
    if (dynamics && dynamics.preset !== undefined) {
      const p = this.preset(dynamics.preset);
      if (p) return { dim: p.state.dim, position: p.state.position_indices, velocity: p.state.velocity_indices, controlDim: p.control_dim };
    }
    const A = dynamics && Array.isArray(dynamics.A) ? dynamics.A : null;
    const B = dynamics && Array.isArray(dynamics.B) ? dynamics.B : null;
    const dim = A ? A.length : 4;
    const controlDim = B && Array.isArray(B[0]) ? B[0].length : 2;
    return { dim, position: [0, 1], velocity: [], controlDim };
  }

  // Labels of the state components: x1.. for positions, v1.. for
  // velocities (as the presets name them), s1.. otherwise.
  stateLabels(dynamics) {
    const l = this.layout(dynamics);
    const labels = Array.from({ length: l.dim }, (_, i) => `s${i + 1}`);
    if (dynamics && dynamics.preset === undefined) return Array.from({ length: l.dim }, (_, i) => `x${i + 1}`);
    l.position.forEach((i, k) => { labels[i] = `x${k + 1}`; });
    l.velocity.forEach((i, k) => { labels[i] = `v${k + 1}`; });
    return labels;
  }

  // ---- defaults ----
  presetDefaults(name) {
    const p = this.preset(name);
    const out = {};
    if (p) for (const q of p.parameters) if (schemaDefault(q) !== undefined) out[q.name] = structuredClone(schemaDefault(q));
    return out;
  }

  // The parameter block of an approximation with its defaults, or null.
  approximationParams(name) {
    const a = this.approximation(name);
    return a && a.parameters_key ? a : null;
  }
}

export { schemaDefault };
