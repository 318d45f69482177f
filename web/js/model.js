// What the views need to know about a request's model: where the stations
// are, the observation dimension of each sensor type, and where the goal is
// in the plane.

export const SENSOR_TYPES = [
  ['range_bearing', 'range and bearing to a station'],
  ['range', 'range to a station'],
  ['bearing', 'bearing to a station'],
  ['beacons', 'range and bearing to several stations'],
  ['position', 'position (linear)'],
];

export function stationsOf(model) {
  const s = model && model.sensor;
  if (!s) return [];
  if (s.type === 'beacons' && Array.isArray(s.stations)) return s.stations.filter((p) => Array.isArray(p) && p.length >= 2);
  if (s.type === 'position') return [];
  if (Array.isArray(s.station) && s.station.length >= 2) return [s.station];
  return [];
}

export function observationDim(sensor) {
  if (!sensor) return 0;
  switch (sensor.type) {
    case 'range':
    case 'bearing': return 1;
    case 'beacons': return 2 * (Array.isArray(sensor.stations) ? sensor.stations.length : 0);
    default: return 2;
  }
}

// The goal position: `goal.state` directly, or `goal.mean` mapped back
// through the sensor where that is possible (range and bearing, position).
export function goalPosition(request) {
  const goal = request && request.goal;
  if (!goal) return null;
  if (Array.isArray(goal.state) && goal.state.length >= 2) return goal.state.slice(0, 2);
  const s = request.model && request.model.sensor;
  const m = goal.mean;
  if (!Array.isArray(m) || !s) return null;
  if (s.type === 'position' && m.length >= 2) return m.slice(0, 2);
  if (s.type === 'range_bearing' && m.length >= 2 && Array.isArray(s.station)) {
    return [s.station[0] + m[0] * Math.cos(m[1]), s.station[1] + m[0] * Math.sin(m[1])];
  }
  return null;
}

// A diagonal covariance of dimension n that keeps the diagonal of `old`
// where it can (used when a sensor change alters the observation dimension).
export function resizeDiagonal(old, n, fallback) {
  if (Array.isArray(old) && old.length === n && old.every((r) => Array.isArray(r) && r.length === n)) return old;
  const diag = (i) => (Array.isArray(old) && Array.isArray(old[i % old.length]) && typeof old[i % old.length][i % old.length] === 'number'
    ? old[i % old.length][i % old.length] : fallback);
  return Array.from({ length: n }, (_, i) => Array.from({ length: n }, (_, j) => (i === j ? diag(i) : 0)));
}
