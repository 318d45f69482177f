// Objective and solver fields built from GET /v1/capabilities: an
// approximation (each with its own parameter block, "ut", "ckf", "gh", and
// only that one in the request) or a named agent; defaults as the API's
// (read from its OpenAPI document).

import { getAt, setAt } from './forms.js';
import { schemaDefault } from './capabilities.js';

const MODE = { approximation: 'approximation', agent: 'agent' };

// The API's default of a property of an OpenAPI schema.
export function apiDefault(caps, schema, prop, fallback) {
  const s = caps.schemas[schema];
  const p = s && s.properties && s.properties[prop];
  return p && p.default !== undefined ? p.default : fallback;
}

// Drops every approximation parameter block but `keep`'s from an objective.
export function keepOnlyBlock(caps, objective, keep) {
  for (const a of caps.approximations) {
    if (a.parameters_key && a.name !== keep && objective[a.parameters_key] !== undefined) delete objective[a.parameters_key];
  }
}

export function approximationParamFields(caps, base, approxOf, group) {
  const fields = [];
  for (const a of caps.approximations) {
    if (!a.parameters_key) continue;
    for (const p of a.parameters) {
      const def = schemaDefault(p);
      const kind = p.kind === 'integer' ? 'int' : (p.kind === 'choice' ? 'select' : 'number');
      const f = {
        group, path: `${base}/${a.parameters_key}/${p.name}`, label: `${a.name} ${p.name}: ${p.description}`, kind, optional: true,
        placeholder: def !== undefined ? `default ${def}` : 'server default',
        when: (r) => approxOf(r) === a.name,
      };
      if (kind === 'select') f.options = (p.schema && p.schema.enum) || [];
      fields.push(f);
    }
  }
  return fields;
}

// Fields of an objective at `base` ("/objective"); `agents` filters the
// agents offered (the landscape takes no MPC).
export function objectiveFields(caps, base = '/objective', { group = 'Objective' } = {}) {
  const usesAgent = (r) => { const o = getAt(r, base); return Boolean(o && o.agent !== undefined); };
  const approxOf = (r) => { const o = getAt(r, base); return o && !usesAgent(r) ? o.approximation : null; };
  const wrapDefault = apiDefault(caps, 'ObjectiveExplicit', 'wrap_angles', true);
  const ambDefault = apiDefault(caps, 'ObjectiveExplicit', 'ambiguity', true);
  const etaDefault = apiDefault(caps, 'ObjectiveExplicit', 'control_precision', undefined);
  return [
    {
      group, path: `${base}#mode`, aliases: [`${base}/agent`], label: 'Objective given as', kind: 'select',
      options: [[MODE.approximation, 'an approximation (with or without ambiguity)'], [MODE.agent, 'a named agent']],
      get: (r) => (usesAgent(r) ? MODE.agent : MODE.approximation),
      set: (r, v) => {
        const o = getAt(r, base) || {};
        const keep = {};
        if (o.control_precision !== undefined) keep.control_precision = o.control_precision;
        if (o.wrap_angles !== undefined) keep.wrap_angles = o.wrap_angles;
        setAt(r, base, v === MODE.agent ? { agent: caps.agents[0].name, ...keep } : { approximation: caps.approximations[0].name, ambiguity: true, ...keep });
      },
    },
    {
      group, path: `${base}/agent`, label: 'Agent', kind: 'select',
      options: caps.agents.map((a) => [a.name, `${a.name}: ${a.description}`]), when: usesAgent,
      set: (r, v) => { const o = getAt(r, base); o.agent = v; keepOnlyBlock(caps, o, null); },
    },
    {
      group, path: `${base}/approximation`, label: 'Approximation', kind: 'select',
      options: caps.approximations.map((a) => [a.name, `${a.name}: ${a.description}`]),
      when: (r) => !usesAgent(r),
      set: (r, v) => { const o = getAt(r, base); o.approximation = v; keepOnlyBlock(caps, o, v); },
    },
    ...approximationParamFields(caps, base, approxOf, group),
    { group, path: `${base}/ambiguity`, label: 'Include the ambiguity term', kind: 'checkbox', defaultValue: ambDefault, when: (r) => !usesAgent(r) },
    { group, path: `${base}/control_precision`, label: 'Control precision eta', kind: 'number', optional: true, placeholder: etaDefault !== undefined ? `default ${etaDefault}` : 'server default' },
    {
      group, path: `${base}/wrap_angles`, label: 'Wrap angle differences into (-pi, pi]', kind: 'checkbox', defaultValue: wrapDefault,
      help: `The API's default is ${wrapDefault ? 'on' : 'off'}; off treats angles as plain numbers, as the paper does.`,
    },
  ];
}

export function solverFields(caps, base = '/solver', group = 'Planning') {
  return [
    { group, path: `${base}/strategy`, label: 'Search strategy', kind: 'select', optional: true, options: caps.strategies.map((s) => [s.name, `${s.name}: ${s.description}`]) },
    { group, path: `${base}/algorithm`, label: 'Solver algorithm', kind: 'select', optional: true, options: caps.algorithms.map((a) => [a.name, `${a.name}: ${a.description}`]) },
    { group, path: `${base}/max_evaluations`, label: 'Maximum evaluations', kind: 'int', optional: true, placeholder: `default ${apiDefault(caps, 'SolverOptions', 'max_evaluations', '')}` },
    { group, path: `${base}/time_limit_ms`, label: 'Time limit (ms)', kind: 'number', optional: true },
  ];
}
