// A run's figures: the paper's Figure 3 (mean true position per agent with
// a standard-error ribbon, and the mean estimate), the positions over steps,
// and the playback of one repetition at one step (the true path so far, the
// belief's 1-sigma ellipse, the horizon planned at that step, the
// observation and the goal).

import { agentColor, withAlpha } from './colors.js';
import { ellipsePoints, fmt, meanAndSe, ribbonPolygon } from './geometry.js';
import { goalPosition, stationsOf } from './model.js';
import { axis, baseLayout, draw, keepOutTraces, pointTrace, stationTrace } from './plots.js';
import { block } from './plan.js';

// Rows keep every position component (x1, x2 and x3 of a 3-D state): the
// planar figures draw the first two, the time plot all of them.
const posAll = (row) => row.slice();
// Standard errors may be null where they are undefined (a single repetition).
const seAll = (row) => row.map((v) => (typeof v === 'number' && Number.isFinite(v) ? v : 0));

// Figure 3's series per agent from the summary's trajectory block, or null
// when a summary lacks it.
export function seriesFromSummary(entries) {
  const out = [];
  for (const { name, stats } of entries) {
    const tj = stats.trajectory;
    if (!tj || !Array.isArray(tj.true_mean) || !Array.isArray(tj.true_se) || !Array.isArray(tj.estimate_mean)) return null;
    out.push({ name, trueMean: tj.true_mean.map(posAll), trueSe: tj.true_se.map(seAll), estMean: tj.estimate_mean.map(posAll), source: 'summary' });
  }
  return out;
}

// The same series computed from stored trials (positions at `pos`), over
// the repetitions that ran every step, as the server's summary does.
export function seriesFromTrials(agents, trials, pos) {
  const out = [];
  const at = (row) => pos.map((i) => row[i]);
  for (const name of agents) {
    const all = trials.filter((t) => t.agent === name);
    const longest = Math.max(0, ...all.map((t) => (t.true_states || []).length));
    const complete = all.filter((t) => (t.true_states || []).length === longest && !(t.status && t.status.ok === false));
    const mine = complete.length ? complete : all;
    if (!mine.length) continue;
    const truth = meanAndSe(mine.map((t) => t.true_states.map(at)), pos.length);
    const est = meanAndSe(mine.map((t) => (t.estimates || []).map((e) => at(e.mean))), pos.length);
    out.push({ name, trueMean: truth.mean, trueSe: truth.se, estMean: est.mean, source: 'trajectories' });
  }
  return out;
}

export function scenarioMarkers(caps, scenario, start) {
  const markers = [];
  const stations = stationsOf(caps, scenario.model);
  if (stations.length) markers.push(stationTrace(stations));
  markers.push(...keepOutTraces(scenario.constraints));
  if (start) markers.push(pointTrace('start', 'start', start, 'circle-open'));
  const goal = goalPosition(caps, { goal: scenario.goal, goal_position: scenario.goal_position }, scenario.model);
  if (goal) markers.push(pointTrace('goal', 'goal', goal, 'star'));
  return markers;
}

export function drawFigure3(el, { series, reps = [], markers, labels, allReps }) {
  const traces = [];
  for (const r of reps) {
    traces.push({
      type: 'scatter', mode: 'lines', name: `${r.name} repetitions`, legendgroup: r.name, showlegend: false,
      x: r.x, y: r.y, line: { color: withAlpha(agentColor(r.name), allReps ? 0.3 : 0.8), width: 1 },
      hoverinfo: 'skip', meta: { kind: 'repetitions', agent: r.name },
    });
  }
  for (const s of series) {
    const color = agentColor(s.name);
    const rib = ribbonPolygon(s.trueMean, s.trueSe);
    traces.push({
      type: 'scatter', mode: 'lines', name: `${s.name} ±1 SE`, legendgroup: s.name, showlegend: false,
      x: rib.x, y: rib.y, fill: 'toself', fillcolor: withAlpha(color, 0.22), line: { width: 0, color },
      hoverinfo: 'skip', meta: { kind: 'ribbon', agent: s.name },
    });
    traces.push({
      type: 'scatter', mode: 'lines+markers', name: `${s.name} mean true`, legendgroup: s.name,
      x: s.trueMean.map((p) => p[0]), y: s.trueMean.map((p) => p[1]), customdata: s.trueMean.map((p, t) => [t, ...p.slice(2)]),
      line: { color, width: 2.5 }, marker: { size: 4, color },
      hovertemplate: `${s.name} mean true, step %{customdata[0]}: (%{x:.4g}, %{y:.4g}${(s.trueMean[0] || []).slice(2).map((_, i) => `, %{customdata[${i + 1}]:.4g}`).join('')})<extra></extra>`,
      meta: { kind: 'mean-true', agent: s.name, source: s.source },
    });
    traces.push({
      type: 'scatter', mode: 'lines', name: `${s.name} mean estimate`, legendgroup: s.name,
      x: s.estMean.map((p) => p[0]), y: s.estMean.map((p) => p[1]),
      line: { color, width: 1.8, dash: 'dash' },
      hovertemplate: `${s.name} mean estimate: (%{x:.4g}, %{y:.4g})<extra></extra>`,
      meta: { kind: 'mean-estimate', agent: s.name, source: s.source },
    });
  }
  draw(el, traces.concat(markers), baseLayout({
    title: { text: 'Mean trajectories (Figure 3)', x: 0.02, font: { size: 15 } },
    xaxis: axis(labels[0]),
    yaxis: axis(labels[1], { scaleanchor: 'x', scaleratio: 1 }),
    legend: { orientation: 'v', x: 1.01, y: 1, xanchor: 'left', font: { size: 12 } },
    margin: { l: 56, r: 8, t: 40, b: 48 },
  }));
}

// Every position component against the step, one panel each.
export function drawTimePlot(el, series, labels) {
  const tt = [];
  const dims = Math.max(2, ...series.map((s) => (s.trueMean[0] || []).length));
  for (const s of series) {
    const color = agentColor(s.name);
    const steps = s.trueMean.map((_, t) => t);
    for (let c = 0; c < dims; c++) {
      const yaxis = c === 0 ? 'y' : `y${c + 1}`;
      const up = s.trueMean.map((p, t) => p[c] + s.trueSe[t][c]);
      const lo = s.trueMean.map((p, t) => p[c] - s.trueSe[t][c]);
      tt.push({
        type: 'scatter', mode: 'lines', x: steps.concat([...steps].reverse()), y: up.concat(lo.reverse()), yaxis,
        fill: 'toself', fillcolor: withAlpha(color, 0.22), line: { width: 0 }, hoverinfo: 'skip', showlegend: false, legendgroup: s.name,
        meta: { kind: 'time-ribbon', agent: s.name, component: c },
      });
      tt.push({
        type: 'scatter', mode: 'lines', name: s.name, x: steps, y: s.trueMean.map((p) => p[c]), yaxis, legendgroup: s.name,
        showlegend: c === 0, line: { color, width: 2 },
        hovertemplate: `${s.name}, step %{x}: ${labels[c]} = %{y:.4g}<extra></extra>`,
        meta: { kind: 'time-mean', agent: s.name, component: c },
      });
    }
  }
  const gap = 0.12 / (dims - 1);
  const h = (1 - gap * (dims - 1)) / dims;
  const layout = baseLayout({
    title: { text: 'Mean true position per step', x: 0.02, font: { size: 14 } },
    xaxis: axis('step', { anchor: `y${dims}`, ...(series.some((q) => q.trueMean.length > 16) ? {} : { dtick: 1 }) }),
    legend: { orientation: 'h', x: 0, y: 1.0, yanchor: 'bottom', font: { size: 11 } },
    margin: { l: 56, r: 8, t: 56, b: 40 },
  });
  for (let c = 0; c < dims; c++) {
    const top = 1 - c * (h + gap);
    layout[c === 0 ? 'yaxis' : `yaxis${c + 1}`] = axis(labels[c] || `x${c + 1}`, { domain: [Math.max(0, top - h), top], anchor: 'x' });
  }
  draw(el, tt, layout);
}

// One repetition at step t.
export function drawPlayback(el, { trial, t, pos, labels, markers, outputs }) {
  const color = agentColor(trial.agent);
  const at = (row) => [row[pos[0]], row[pos[1]]];
  const truth = (trial.true_states || []).filter(Boolean).map(at);
  const traces = [{
    type: 'scatter', mode: 'lines', name: 'true path', x: truth.map((p) => p[0]), y: truth.map((p) => p[1]),
    line: { color: withAlpha(color, 0.25), width: 1 }, hoverinfo: 'skip', meta: { kind: 'playback-path-all' },
  }, {
    type: 'scatter', mode: 'lines+markers', name: `true path to step ${t}`, x: truth.slice(0, t + 1).map((p) => p[0]), y: truth.slice(0, t + 1).map((p) => p[1]),
    line: { color, width: 2.5 }, marker: { size: 4, color }, meta: { kind: 'playback-path' },
  }];
  const est = trial.estimates && trial.estimates[t];
  if (est && Array.isArray(est.mean) && Array.isArray(est.cov)) {
    const c = at(est.mean);
    const e = ellipsePoints(c, block(est.cov, pos));
    traces.push({
      type: 'scatter', mode: 'lines', name: 'belief 1-sigma', x: e.x, y: e.y, fill: 'toself', fillcolor: withAlpha(color, 0.12),
      line: { color, width: 1.5, dash: 'dash' }, hoverinfo: 'skip', meta: { kind: 'playback-belief', step: t },
    });
    traces.push({
      type: 'scatter', mode: 'markers', name: 'belief mean', x: [c[0]], y: [c[1]], marker: { symbol: 'circle-open', size: 10, color },
      meta: { kind: 'playback-estimate', step: t },
    });
  }
  const planned = trial.planned && trial.planned[t];
  if (Array.isArray(planned) && planned.length) {
    const from = est && Array.isArray(est.mean) ? [at(est.mean)] : [];
    const pts = from.concat(planned.filter(Boolean).map(at));
    traces.push({
      type: 'scatter', mode: 'lines+markers', name: `horizon planned at step ${t}`, x: pts.map((p) => p[0]), y: pts.map((p) => p[1]),
      line: { color: '#5f6670', width: 1.5, dash: 'dot' }, marker: { size: 6, symbol: 'diamond', color: '#5f6670' },
      meta: { kind: 'playback-planned', step: t },
    });
  }
  if (truth[t]) {
    traces.push({
      type: 'scatter', mode: 'markers', name: `true position at step ${t}`, x: [truth[t][0]], y: [truth[t][1]],
      marker: { size: 11, color }, meta: { kind: 'playback-true', step: t },
    });
  }
  draw(el, traces.concat(markers), baseLayout({
    title: { text: `${trial.agent}, repetition ${trial.rep + 1}, step ${t}`, x: 0.02, font: { size: 14 } },
    xaxis: axis(labels[0]),
    yaxis: axis(labels[1], { scaleanchor: 'x', scaleratio: 1 }),
    legend: { orientation: 'v', x: 1.01, y: 1, xanchor: 'left', font: { size: 11 } },
    margin: { l: 56, r: 8, t: 40, b: 48 },
    uirevision: `playback-${trial.agent}-${trial.rep}`,
  }));
  // The observation that arrived at step t (none before the first move).
  const y = t > 0 && trial.observations ? trial.observations[t - 1] : null;
  const u = trial.controls ? trial.controls[t] : null;
  const parts = [];
  parts.push(y ? `observation at step ${t}: ${y.map((v, i) => `${outputs[i] ? outputs[i].name : `y${i + 1}`} = ${fmt(v, 5)}`).join(', ')}` : `no observation at step ${t} (the prior)`);
  if (u) parts.push(`control applied: [${u.map((v) => fmt(v, 4)).join(', ')}]`);
  return parts.join('; ');
}
