// The scenario editor on a planar plot: a "Place" selector next to the plot
// (start, goal, each station, a new station) and, while one is chosen, a
// click on the plot puts it there and dragging moves it; the form and its
// JSON follow. Shared by the Plan and Landscape views.

// Data coordinates of a pointer event over a Plotly graph's (first or
// named) axes, or null outside the plotting area.
export function dataPoint(gd, ev, xname = 'xaxis', yname = 'yaxis') {
  const fl = gd._fullLayout;
  if (!fl || !fl[xname] || !fl[yname]) return null;
  const xa = fl[xname];
  const ya = fl[yname];
  const rect = gd.getBoundingClientRect();
  const px = ev.clientX - rect.left - xa._offset;
  const py = ev.clientY - rect.top - ya._offset;
  if (px < 0 || py < 0 || px > xa._length || py > ya._length) return null;
  return [xa.p2l(px), ya.p2l(py)];
}

export class Placer {
  // select: the <select> of what to place; targets(): [{id, label}];
  // place(id, point, {final}) writes it into the request; axes(): the
  // [xaxis, yaxis] layout names a click is read in.
  constructor({ plot, select, targets, place, axes = () => ['xaxis', 'yaxis'], onMode = () => {}, widen = true }) {
    this.plot = plot;
    this.widen = widen;
    this.select = select;
    this.targets = targets;
    this.place = place;
    this.axes = axes;
    this.onMode = onMode;
    this.dragging = null;
    this.fill();
    select.addEventListener('change', () => {
      // Axes stay put while placing (a new point would rescale them under
      // the pointer); zoom and pan come back with "nothing".
      this.frozen = this.active() ? this.ranges() : null;
      this.onMode(this.active());
    });
    // Capture phase: Plotly's zoom layer does not see a placement.
    plot.addEventListener('pointerdown', (ev) => this.down(ev), true);
    window.addEventListener('pointermove', (ev) => this.move(ev));
    window.addEventListener('pointerup', (ev) => this.up(ev));
  }

  active() { return Boolean(this.select.value); }

  ranges() {
    const fl = this.plot._fullLayout;
    const [xa, ya] = this.axes();
    if (!fl || !fl[xa] || !fl[ya]) return null;
    // A quarter more on every side, room to place beyond what is drawn.
    const widen = ([lo, hi]) => [lo - 0.25 * (hi - lo), hi + 0.25 * (hi - lo)];
    return this.widen ? { x: widen(fl[xa].range), y: widen(fl[ya].range) } : { x: fl[xa].range.slice(), y: fl[ya].range.slice() };
  }

  // Layout members that keep the axes where they are while placing.
  axisRanges() {
    if (!this.active() || !this.frozen) return {};
    return { x: { range: this.frozen.x, autorange: false }, y: { range: this.frozen.y, autorange: false } };
  }

  // Refreshes the choices (the number of stations may have changed).
  fill() {
    const keep = this.select.value;
    this.select.textContent = '';
    const off = document.createElement('option');
    off.value = '';
    off.textContent = 'nothing (zoom and pan)';
    this.select.append(off);
    for (const t of this.targets()) {
      const o = document.createElement('option');
      o.value = t.id;
      o.textContent = t.label;
      this.select.append(o);
    }
    this.select.value = [...this.select.options].some((o) => o.value === keep) ? keep : '';
  }

  point(ev) {
    const [xa, ya] = this.axes();
    return dataPoint(this.plot, ev, xa, ya);
  }

  down(ev) {
    const id = this.select.value;
    if (!id || ev.button !== 0) return;
    const p = this.point(ev);
    if (!p) return;
    ev.preventDefault();
    ev.stopPropagation();
    // "Add a station" places a new one, which is then the one dragged.
    const placed = this.place(id, p, { final: false });
    this.dragging = placed || id;
  }

  move(ev) {
    if (!this.dragging) return;
    const p = this.point(ev);
    if (p) this.place(this.dragging, p, { final: false });
  }

  up(ev) {
    if (!this.dragging) return;
    const p = this.point(ev);
    const id = this.dragging;
    this.dragging = null;
    if (p) this.place(id, p, { final: true });
    this.fill();
    if (id !== this.select.value && [...this.select.options].some((o) => o.value === id)) this.select.value = id;
  }
}
