// Small numerical helpers for drawing: covariance ellipses, means and
// standard errors over repetitions, and 2-D ribbons along a trajectory.

// Points of the 1-sigma ellipse {p : (p - c)^T P^-1 (p - c) = 1} of a 2x2
// covariance P centred at c, closed, from the eigen-decomposition of P.
export function ellipsePoints(c, P, n = 64) {
  const a = P[0][0];
  const b = (P[0][1] + P[1][0]) / 2;
  const d = P[1][1];
  const tr = (a + d) / 2;
  const disc = Math.sqrt(Math.max(0, ((a - d) / 2) ** 2 + b * b));
  const l1 = Math.max(0, tr + disc);
  const l2 = Math.max(0, tr - disc);
  // Eigenvector of l1; (1, 0) when P is already diagonal with a >= d.
  let vx;
  let vy;
  if (Math.abs(b) > 1e-300) { vx = l1 - d; vy = b; } else if (a >= d) { vx = 1; vy = 0; } else { vx = 0; vy = 1; }
  const norm = Math.hypot(vx, vy) || 1;
  vx /= norm; vy /= norm;
  const r1 = Math.sqrt(l1);
  const r2 = Math.sqrt(l2);
  const xs = [];
  const ys = [];
  for (let k = 0; k <= n; k++) {
    const t = (2 * Math.PI * k) / n;
    const u = r1 * Math.cos(t);
    const v = r2 * Math.sin(t);
    xs.push(c[0] + u * vx - v * vy);
    ys.push(c[1] + u * vy + v * vx);
  }
  return { x: xs, y: ys };
}

export function positionBlock(cov) {
  return [[cov[0][0], cov[0][1]], [cov[1][0], cov[1][1]]];
}

// Mean and standard error (sample sd / sqrt(n)) per step and per column of
// a list of equally long trajectories (rows of [x1, x2, ...]). Steps where a
// trajectory stopped early use the trajectories that reached them.
export function meanAndSe(trajs, cols = 2) {
  const len = Math.max(0, ...trajs.map((t) => t.length));
  const mean = [];
  const se = [];
  for (let t = 0; t < len; t++) {
    const rows = trajs.filter((tr) => tr.length > t).map((tr) => tr[t]);
    const n = rows.length;
    const m = [];
    const s = [];
    for (let c = 0; c < cols; c++) {
      const mu = rows.reduce((acc, r) => acc + r[c], 0) / n;
      const varc = n > 1 ? rows.reduce((acc, r) => acc + (r[c] - mu) ** 2, 0) / (n - 1) : 0;
      m.push(mu);
      s.push(Math.sqrt(varc / n));
    }
    mean.push(m);
    se.push(s);
  }
  return { mean, se };
}

// A closed polygon around a planar path: at each point the half-width is the
// standard error projected on the path's normal (the two coordinates' errors
// taken as independent), so the ribbon shows how far the mean could be off
// across the path.
export function ribbonPolygon(mean, se) {
  const n = mean.length;
  const left = [];
  const right = [];
  let last = [1, 0];
  for (let t = 0; t < n; t++) {
    const a = mean[Math.max(0, t - 1)];
    const b = mean[Math.min(n - 1, t + 1)];
    let tx = b[0] - a[0];
    let ty = b[1] - a[1];
    const len = Math.hypot(tx, ty);
    let nx;
    let ny;
    if (len > 1e-12) { nx = -ty / len; ny = tx / len; last = [nx, ny]; } else { [nx, ny] = last; }
    const w = Math.sqrt((nx * se[t][0]) ** 2 + (ny * se[t][1]) ** 2);
    left.push([mean[t][0] + w * nx, mean[t][1] + w * ny]);
    right.push([mean[t][0] - w * nx, mean[t][1] - w * ny]);
  }
  const poly = left.concat(right.reverse());
  if (poly.length) poly.push(poly[0]);
  return { x: poly.map((p) => p[0]), y: poly.map((p) => p[1]) };
}

// The value at quantile q (0..1) of the finite numbers in a nested array.
export function quantile(values, q) {
  const flat = [];
  const walk = (v) => {
    if (Array.isArray(v)) v.forEach(walk);
    else if (typeof v === 'number' && Number.isFinite(v)) flat.push(v);
  };
  walk(values);
  if (flat.length === 0) return NaN;
  flat.sort((x, y) => x - y);
  const pos = (flat.length - 1) * q;
  const lo = Math.floor(pos);
  const hi = Math.ceil(pos);
  return flat[lo] + (flat[hi] - flat[lo]) * (pos - lo);
}

export function fmt(v, digits = 4) {
  if (v === null || v === undefined) return '—';
  if (typeof v !== 'number') return String(v);
  if (!Number.isFinite(v)) return String(v);
  if (v === 0) return '0';
  const a = Math.abs(v);
  if (a >= 1e5 || a < 1e-3) return v.toExponential(digits - 1);
  return Number(v.toPrecision(digits)).toString();
}
