// Thin wrapper over Plotly (loaded by index.html from node_modules): one
// configuration for every graph, and redraws that survive hidden tabs.

// The data of a graph as CSV: one block per trace with its name, x, y (and
// z for maps), so that every exported picture comes with its numbers.
export function figureCsv(gd) {
  const cell = (v) => {
    if (v === null || v === undefined) return '';
    const t = String(v);
    return /[",\n]/.test(t) ? `"${t.replace(/"/g, '""')}"` : t;
  };
  const lines = ['trace,kind,index,x,y,z'];
  (gd.data || []).forEach((t, k) => {
    const name = t.name || (t.meta && t.meta.kind) || `trace ${k + 1}`;
    const kind = (t.meta && t.meta.kind) || t.type || '';
    if (Array.isArray(t.z)) {
      // Maps: x and y are the grid axes, z[j][i] (or z[i][j] when transposed).
      const xs = t.x || [];
      const ys = t.y || [];
      xs.forEach((x, i) => ys.forEach((y, j) => {
        const z = t.transpose ? (t.z[i] || [])[j] : (t.z[j] || [])[i];
        lines.push([name, kind, `${i}:${j}`, x, y, z].map(cell).join(','));
      }));
      return;
    }
    const xs = t.x || [];
    const ys = t.y || [];
    for (let i = 0; i < Math.max(xs.length, ys.length); i++) {
      if (xs[i] === null && ys[i] === null) continue;
      lines.push([name, kind, i, xs[i], ys[i], ''].map(cell).join(','));
    }
  });
  return `${lines.join('\n')}\n`;
}

export function downloadText(filename, text, type) {
  const blob = new Blob([text], { type });
  const url = URL.createObjectURL(blob);
  const a = document.createElement('a');
  a.href = url;
  a.download = filename;
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(url), 1000);
}

const fileName = (gd) => `efeplan-${gd.id || 'figure'}`;

// Every graph exports as PNG and SVG with its data as CSV, all made in the
// browser. Plotly's cloud button ("share" / send data to Chart Studio) is
// switched off and removed: nothing on this page uploads a lab's data.
function exportButtons() {
  const P = window.Plotly;
  const icon = P && P.Icons ? P.Icons.disk : undefined;
  return [
    { name: 'downloadSvg', title: 'Download as SVG', icon, click: (gd) => P.downloadImage(gd, { format: 'svg', filename: fileName(gd) }) },
    { name: 'downloadCsv', title: 'Download the data as CSV', icon: P && P.Icons ? P.Icons.tooltip_basic : undefined, click: (gd) => downloadText(`${fileName(gd)}.csv`, figureCsv(gd), 'text/csv') },
  ];
}

export const PLOT_CONFIG = Object.freeze({
  responsive: true,
  displaylogo: false,
  showSendToCloud: false,
  showLink: false,
  scrollZoom: false,
  modeBarButtonsToRemove: ['select2d', 'lasso2d', 'autoScale2d', 'sendDataToCloud'],
  toImageButtonOptions: { format: 'png', scale: 2 },
});

function config(gd) {
  return { ...PLOT_CONFIG, modeBarButtonsToAdd: exportButtons(), toImageButtonOptions: { format: 'png', scale: 2, filename: fileName(gd) } };
}

export const FONT = { family: 'system-ui, -apple-system, "Segoe UI", Roboto, "Liberation Sans", sans-serif', size: 13, color: '#1f2328' };

export function baseLayout(extra = {}) {
  return {
    font: FONT,
    margin: { l: 56, r: 16, t: 36, b: 48 },
    paper_bgcolor: '#ffffff',
    plot_bgcolor: '#ffffff',
    hovermode: 'closest',
    legend: { orientation: 'h', x: 0, y: -0.14, yanchor: 'top', font: { size: 12 } },
    ...extra,
  };
}

export function axis(title, extra = {}) {
  return {
    title: { text: title, standoff: 6 },
    zeroline: false,
    gridcolor: '#e6e8eb',
    linecolor: '#9aa0a6',
    mirror: true,
    ticks: 'outside',
    ...extra,
  };
}

function plotly() {
  if (!window.Plotly) throw new Error('The plotting library did not load (node_modules/plotly.js-cartesian-dist-min); run `npm ci` in web/.');
  return window.Plotly;
}

export function draw(el, data, layout) {
  return plotly().react(el, data, layout, config(el));
}

export function purge(el) {
  if (window.Plotly && el.data) window.Plotly.purge(el);
}

// Plotly sizes a graph from its container, so graphs drawn or resized while
// their tab was hidden are resized when it shows.
export function resizeWithin(root) {
  if (!window.Plotly) return;
  for (const el of root.querySelectorAll('.js-plotly-plot')) window.Plotly.Plots.resize(el);
}

// Static markers that every planar view shares.
export function stationTrace(stations) {
  return {
    type: 'scatter', mode: 'markers', name: stations.length > 1 ? 'stations' : 'station',
    x: stations.map((s) => s[0]), y: stations.map((s) => s[1]),
    marker: { symbol: 'square', size: 11, color: '#1f2328', line: { color: '#ffffff', width: 1.5 } },
    hovertemplate: 'station (%{x:.3g}, %{y:.3g})<extra></extra>',
    meta: { kind: 'station' },
  };
}

export function pointTrace(kind, name, p, symbol, color = '#1f2328') {
  return {
    type: 'scatter', mode: 'markers', name,
    x: [p[0]], y: [p[1]],
    marker: { symbol, size: 12, color, line: { color, width: 2 } },
    hovertemplate: `${name} (%{x:.3g}, %{y:.3g})<extra></extra>`,
    meta: { kind },
  };
}
