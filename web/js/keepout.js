// Keep-out disks (the API's `constraints`: {"keep_out": [{"center",
// "radius"}], "max_probability"}) in the scenario editor: typed one disk a
// line, added and removed with buttons, and placed on the plot (a centre by
// clicking or dragging, a radius by dragging its rim). Shared by the Plan
// view (/constraints) and the Runs form (/scenario/constraints).

import { InputError, deleteAt, getAt, setAt } from './forms.js';
import { apiDefault } from './objective.js';
import { fmt } from './geometry.js';

const NEW_RADIUS = 0.3;
const round = (v) => Number(v.toFixed(3));

export function disksOf(request, base) {
  const c = getAt(request, base);
  return c && Array.isArray(c.keep_out) ? c.keep_out : [];
}

// Writes the disk list; no disk is no constraint (the block goes away).
function setDisks(request, base, disks) {
  if (disks.length === 0) { deleteAt(request, base); return; }
  const c = getAt(request, base);
  if (c && typeof c === 'object') c.keep_out = disks;
  else setAt(request, base, { keep_out: disks });
}

// The disk-count limit and the default probability, from the OpenAPI document.
export function keepOutLimits(caps) {
  const s = caps.schemas.KeepOutConstraints;
  const max = s && s.properties && s.properties.keep_out && s.properties.keep_out.maxItems;
  return { maxDisks: max || 16, defaultP: apiDefault(caps, 'KeepOutConstraints', 'max_probability', 0.05) };
}

export function keepOutFields(caps, base = '/constraints', { group = 'Keep-out zones', when = () => true } = {}) {
  const { maxDisks, defaultP } = keepOutLimits(caps);
  const has = (r) => disksOf(r, base).length > 0;
  return [
    {
      group, when, path: `${base}/keep_out`, kind: 'matrix', rows: 3,
      label: (r) => `Keep-out disks (${disksOf(r, base).length}): one a line, centre x1, centre x2, radius`,
      optional: true, placeholder: 'none: add a disk, or type "0 0 0.3"',
      help: 'At every planned step and for every disk the plan keeps P(position in disk) at most the maximum probability. Place a centre or drag a rim on the plot.',
      get: (r) => disksOf(r, base).map((d) => [...(Array.isArray(d.center) ? d.center : []), d.radius]),
      set: (r, rows) => {
        const disks = (rows || []).map((row, i) => {
          if (!Array.isArray(row) || row.length !== 3) throw new InputError(`Line ${i + 1}: write the centre's x1 and x2 and the radius (3 numbers).`);
          return { center: [row[0], row[1]], radius: row[2] };
        });
        setDisks(r, base, disks);
      },
      buttons: (r) => {
        const disks = disksOf(r, base);
        const out = [];
        if (disks.length < maxDisks) {
          out.push({
            label: 'Add a keep-out disk',
            run: (q) => {
              const list = disksOf(q, base).slice();
              const last = list[list.length - 1];
              list.push(last ? { center: [round(last.center[0] + 2 * last.radius), last.center[1]], radius: last.radius } : { center: [0, 0], radius: NEW_RADIUS });
              setDisks(q, base, list);
            },
          });
        }
        disks.forEach((d, k) => out.push({
          label: `Remove disk ${k + 1}`,
          aria: `Remove keep-out disk ${k + 1} at (${fmt(d.center[0], 3)}, ${fmt(d.center[1], 3)})`,
          run: (q) => setDisks(q, base, disksOf(q, base).filter((_, j) => j !== k)),
        }));
        return out;
      },
    },
    {
      group, path: `${base}/max_probability`, kind: 'number', optional: true, placeholder: `default ${defaultP}`,
      label: 'Maximum probability of being in a disk, per step and disk (0 < p < 1)',
      when: (r) => when(r) && has(r),
    },
  ];
}

// Placement choices of the disks: each centre and rim, and a new disk.
export function keepOutTargets(caps, request, base) {
  const disks = disksOf(request, base);
  const out = [];
  disks.forEach((_, k) => {
    out.push({ id: `keepout:${k}`, label: `keep-out disk ${k + 1}: centre` });
    out.push({ id: `keepout-radius:${k}`, label: `keep-out disk ${k + 1}: radius (drag to the rim)` });
  });
  if (disks.length < keepOutLimits(caps).maxDisks) out.push({ id: 'keepout:new', label: 'a new keep-out disk' });
  return out;
}

// Writes a placed point into the disks; returns the id now dragged, or null
// when `id` is not a disk's.
export function placeKeepOut(request, base, id, pt) {
  if (!id.startsWith('keepout')) return null;
  const p = [round(pt[0]), round(pt[1])];
  const disks = disksOf(request, base).slice();
  if (id === 'keepout:new') {
    disks.push({ center: p, radius: NEW_RADIUS });
    setDisks(request, base, disks);
    return `keepout:${disks.length - 1}`;
  }
  const k = Number(id.split(':')[1]);
  const d = disks[k];
  if (!d) return id;
  if (id.startsWith('keepout-radius')) {
    const r = Math.hypot(p[0] - d.center[0], p[1] - d.center[1]);
    disks[k] = { ...d, radius: Math.max(0.001, round(r)) };
  } else {
    disks[k] = { ...d, center: p };
  }
  setDisks(request, base, disks);
  return id;
}
