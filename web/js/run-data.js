// The Runs view's readers of what /v1/runs answers (the shapes of
// api/openapi.json: Run, RunList, Trajectories, AgentSummary), its paged
// trajectory loads, and the remaining-time estimate of a running run.

import { api } from './api.js';

export const TERMINAL = new Set(['done', 'failed', 'cancelled']);

// The summary metrics of the contract, in the order of the table.
export const METRICS = [
  ['final_distance_mean', 'Final distance to goal'],
  ['min_station_distance_mean', 'Closest approach to a station'],
  ['estimation_error_mean', 'Estimation error'],
  ['lost_fraction', 'Lost fraction'],
  ['plan_ms_median', 'Planning time, median (ms)'],
];

// Reported only for a run with keep-out disks.
export const COLLISION = ['collision_fraction', 'Collision fraction (keep-out)'];

// The metrics a summary's table shows: the contract's, and the collision
// fraction when any agent has it.
export function summaryMetrics(entries) {
  return entries.some(({ stats }) => typeof stats.collision_fraction === 'number') ? [...METRICS.slice(0, 4), COLLISION, METRICS[4]] : METRICS;
}

export const isFraction = (key) => key === 'lost_fraction' || key === 'collision_fraction';

const nameOf = (a) => (typeof a === 'string' ? a : (a && a.name) || '?');
// GET /v1/runs lists the agents' names; a run's own record has its config.
export const runAgents = (run) => (Array.isArray(run.agents) ? run.agents : ((run.config && run.config.agents) || [])).map(nameOf);
export const runReps = (run) => run.repetitions ?? (run.config && run.config.repetitions) ?? '';
export const runName = (run) => run.name || '(untitled)';
export const runScenario = (run) => (run.config && run.config.scenario) || {};
// Run ids are long hashes: show a prefix, keep the whole id in a tooltip.
export const shortId = (id) => { const t = String(id); return t.length > 10 ? `${t.slice(0, 8)}…` : t; };
export const progressOf = (run) => ({ completed: Number((run.progress && run.progress.completed) || 0), total: Number((run.progress && run.progress.total) || 0) });

// [{name, stats}] from a summary keyed by agent name.
export function summaryEntries(summary) {
  if (!summary || typeof summary !== 'object') return [];
  return Object.entries(summary).filter(([, v]) => v && typeof v === 'object' && !Array.isArray(v)).map(([name, stats]) => ({ name, stats }));
}

// Every page of a trajectories query (the server names the next page's
// offset, null on the last); onPage(loaded, total) reports the progress.
export async function allPages(path, onPage = () => {}) {
  const out = [];
  let offset = 0;
  for (let pages = 0; pages < 10000; pages += 1) {
    const sep = path.includes('?') ? '&' : '?';
    const d = await api('GET', `${path}${sep}limit=200&offset=${offset}`);
    out.push(...(d.trajectories || []));
    onPage(out.length, d.total);
    if (typeof d.next_offset !== 'number' || d.next_offset <= offset) break;
    offset = d.next_offset;
  }
  return out;
}

// One repetition of one agent: a single small request.
export async function oneTrial(runId, agent, rep) {
  const d = await api('GET', `v1/runs/${encodeURIComponent(runId)}/trajectories?agent=${encodeURIComponent(agent)}&rep=${rep}&limit=1`);
  return (d.trajectories || [])[0] || null;
}

// Remaining time from the progress seen so far: the rate over the samples
// since the first one at which the run was running.
export class Eta {
  constructor() { this.samples = []; }

  add(completed, total, status, now = performance.now()) {
    if (status !== 'running') return;
    this.samples.push({ t: now, c: completed });
    if (this.samples.length > 200) this.samples.splice(1, 1);
    this.total = total;
  }

  // Milliseconds left, or null while there is no rate yet.
  remaining() {
    if (this.samples.length < 2) return null;
    const a = this.samples[0];
    const b = this.samples[this.samples.length - 1];
    const done = b.c - a.c;
    if (done <= 0 || b.t <= a.t) return null;
    return ((this.total - b.c) * (b.t - a.t)) / done;
  }

  text() {
    const ms = this.remaining();
    if (ms === null) return 'estimating the time left…';
    return `about ${duration(ms)} left`;
  }
}

export function duration(ms) {
  const s = Math.max(0, Math.round(ms / 1000));
  if (s < 60) return `${s} s`;
  const m = Math.floor(s / 60);
  if (m < 60) return `${m} min ${s % 60} s`;
  return `${Math.floor(m / 60)} h ${m % 60} min`;
}

export function formatDate(s) {
  if (!s) return '—';
  const d = new Date(s);
  if (Number.isNaN(d.getTime())) return String(s);
  // Local time, compact: 2024-05-01 14:03:59.
  const two = (n) => String(n).padStart(2, '0');
  return `${d.getFullYear()}-${two(d.getMonth() + 1)}-${two(d.getDate())} ${two(d.getHours())}:${two(d.getMinutes())}:${two(d.getSeconds())}`;
}
