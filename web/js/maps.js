// Maps over the plane, one panel per objective on one shared colour axis:
// the Landscape view's EFE (the paper's Figure 2) and the Accuracy view's
// error map (KL of each approximation to the Monte Carlo reference).

import { agentColor } from './colors.js';
import { fmt, quantile } from './geometry.js';
import { axis, baseLayout, draw } from './plots.js';

// names: panel order; values[name]: z over x (columns) and y; returns
// {zmin, zmax} of the shared scale.
export function drawMaps(plot, {
  names, values, x, y, stations = [], goal = null, minimizers = {}, colorTitle, clipPct = 95, style = 'heatmap',
  labels = ['x1', 'x2'], colorscale = 'Viridis', placing = false, kind = 'landscape', log = false, colorOf = agentColor, reversescale = false, ygap = 0.16, height = undefined,
}) {
  const tf = log ? (v) => (typeof v === 'number' && v > 0 ? Math.log10(v) : null) : (v) => v;
  const shown = Object.fromEntries(names.map((n) => [n, log ? values[n].map((col) => col.map(tf)) : values[n]]));
  const all = names.map((n) => shown[n]);
  const zmin = quantile(all, 0);
  const zmax = quantile(all, clipPct / 100);
  const cols = names.length > 1 ? 2 : 1;
  const rows = Math.ceil(names.length / cols);
  const traces = [];
  const layout = baseLayout({
    grid: { rows, columns: cols, pattern: 'independent', xgap: 0.14, ygap },
    coloraxis: {
      cmin: zmin, cmax: zmax, colorscale, reversescale,
      colorbar: { title: { text: colorTitle, side: 'right' }, thickness: 14, len: 0.9 },
    },
    showlegend: false,
    annotations: [],
    margin: { l: 56, r: 16, t: 36, b: 44 },
    dragmode: placing ? false : 'zoom',
    ...(height ? { height } : {}),
  });
  names.forEach((name, k) => {
    const ax = k === 0 ? '' : String(k + 1);
    const xa = `x${ax}`;
    const ya = `y${ax}`;
    const z = shown[name];
    const base = {
      x, y, z, transpose: true, coloraxis: 'coloraxis', xaxis: xa, yaxis: ya, name,
      hovertemplate: `${name}<br>${labels[0]} %{x:.3f}, ${labels[1]} %{y:.3f}<br>%{z:.5g}<extra></extra>`,
      meta: { kind, objective: name, log },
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
    const m = minimizers && minimizers[name];
    if (m) {
      traces.push({
        type: 'scatter', mode: 'markers', xaxis: xa, yaxis: ya, x: [m.x], y: [m.y],
        marker: { symbol: 'x-thin', size: 14, color: '#ff2d55', line: { color: '#ff2d55', width: 3 } },
        hovertemplate: `${name} minimiser (%{x:.4g}, %{y:.4g})<br>value ${fmt(m.value, 6)}<extra></extra>`,
        meta: { kind: 'minimizer', objective: name, value: m.value },
      });
    }
    layout[`xaxis${ax}`] = axis(labels[0], { range: [x[0], x[x.length - 1]], mirror: true, constrain: 'domain' });
    layout[`yaxis${ax}`] = axis(labels[1], { range: [y[0], y[y.length - 1]], scaleanchor: xa, scaleratio: 1, constrain: 'domain' });
    layout.annotations.push({
      text: `<span style="color:${colorOf(name)}">■</span> <b>${name}</b>`, showarrow: false,
      xref: `${xa} domain`, yref: `${ya} domain`, x: 0, y: 1.0, xanchor: 'left', yanchor: 'bottom', font: { size: 14 },
    });
  });
  draw(plot, traces, layout);
  return { zmin, zmax };
}

export function undefinedPoints(z) {
  let n = 0;
  for (const col of z) for (const v of col) if (v === null || !Number.isFinite(v)) n++;
  return n;
}
