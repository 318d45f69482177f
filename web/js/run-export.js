// A run's downloads: the run with its trajectories as JSON, the
// trajectories as CSV (one row per agent, repetition and step), the summary
// as CSV. Built in the browser from what the API answered.

import { downloadText } from './plots.js';
import { summaryEntries } from './run-data.js';

const csvCell = (v) => {
  if (v === null || v === undefined) return '';
  const s = String(v);
  return /[",\n]/.test(s) ? `"${s.replace(/"/g, '""')}"` : s;
};
export const csvLine = (cells) => cells.map(csvCell).join(',');

export function runJson(run, trials) {
  return JSON.stringify({ run, trajectories: trials }, null, 1);
}

export function trajectoriesCsv(trials, stateLabels = null) {
  const dims = (key, f = (r) => r) => Math.max(0, ...trials.map((t) => Math.max(0, ...(t[key] || []).map((r) => (r ? f(r).length : 0)))));
  const nx = dims('true_states');
  const nu = dims('controls');
  const ny = dims('observations');
  const lab = (i) => (stateLabels && stateLabels[i] ? stateLabels[i] : `x${i + 1}`);
  const head = ['agent', 'repetition', 'step',
    ...Array.from({ length: nx }, (_, i) => `true_${lab(i)}`),
    ...Array.from({ length: nx }, (_, i) => `estimate_${lab(i)}`),
    ...Array.from({ length: nu }, (_, i) => `control_u${i + 1}`),
    ...Array.from({ length: ny }, (_, i) => `observation_y${i + 1}`)];
  const lines = [csvLine(head)];
  const pad = (row, n) => Array.from({ length: n }, (_, i) => (row ? row[i] : undefined));
  for (const trial of trials) {
    const T = (trial.true_states || []).length;
    for (let t = 0; t < T; t++) {
      const x = trial.true_states[t];
      const e = trial.estimates && trial.estimates[t] ? trial.estimates[t].mean : null;
      const u = trial.controls ? trial.controls[t] : null;                        // applied at step t
      const y = t > 0 && trial.observations ? trial.observations[t - 1] : null;   // measured at step t
      lines.push(csvLine([trial.agent, trial.rep, t, ...pad(x, nx), ...pad(e, nx), ...pad(u, nu), ...pad(y, ny)]));
    }
  }
  return `${lines.join('\n')}\n`;
}

export function summaryCsv(summary) {
  const entries = summaryEntries(summary);
  const keys = [];
  for (const { stats } of entries) for (const [k, v] of Object.entries(stats)) if ((typeof v === 'number' || typeof v === 'string') && k !== 'name' && !keys.includes(k)) keys.push(k);
  return `${[csvLine(['agent', ...keys]), ...entries.map(({ name, stats }) => csvLine([name, ...keys.map((k) => stats[k])]))].join('\n')}\n`;
}

export { downloadText };
