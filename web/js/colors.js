// One colour per agent, the same in every view (Okabe-Ito palette, readable
// by colour-blind viewers). Plans are coloured by the agent their objective
// corresponds to (ET2 with ambiguity is EFE2, and so on).

export const AGENT_COLORS = Object.freeze({
  EFE1: '#E69F00', // orange
  EFE2: '#0072B2', // blue
  EFER: '#009E73', // bluish green
  EFEU: '#CC79A7', // reddish purple
  MPC: '#D55E00',  // vermilion
});

// Objectives that are no named agent (e.g. UT without ambiguity).
const EXTRA = ['#56B4E9', '#8C6D31', '#6A3D9A', '#7F7F7F', '#B15928'];

export const AGENT_ORDER = ['EFE1', 'EFER', 'EFE2', 'EFEU', 'MPC'];

export function agentColor(name) {
  if (AGENT_COLORS[name]) return AGENT_COLORS[name];
  let h = 0;
  for (const ch of String(name)) h = (h * 31 + ch.charCodeAt(0)) >>> 0;
  return EXTRA[h % EXTRA.length];
}

// A translucent version of a #rrggbb colour, for ribbons and ellipses.
export function withAlpha(hex, alpha) {
  const m = /^#([0-9a-f]{2})([0-9a-f]{2})([0-9a-f]{2})$/i.exec(hex);
  if (!m) return hex;
  return `rgba(${parseInt(m[1], 16)}, ${parseInt(m[2], 16)}, ${parseInt(m[3], 16)}, ${alpha})`;
}

// A colour per approximation of capabilities: the colour of the agent that
// uses it with ambiguity (ET1 as EFE1, ET2 as EFE2, UT as EFEU), the others
// the extra colours in registry order.
export function approximationColors(caps) {
  const out = {};
  let k = 0;
  for (const a of caps.approximations) {
    const agent = caps.agents.find((g) => g.objective && g.objective.approximation === a.name && g.objective.ambiguity !== false);
    out[a.name] = agent ? agentColor(agent.name) : EXTRA[k++ % EXTRA.length];
  }
  return out;
}

// A small square of an agent's colour (or the given one), for labels and tables.
export function swatch(name, color) {
  const s = document.createElement('span');
  s.className = 'swatch';
  s.style.background = typeof color === 'string' ? color : agentColor(name);
  s.setAttribute('aria-hidden', 'true');
  return s;
}

// The agent an objective object stands for: the named agent, or the agent
// of GET /v1/capabilities whose objective has the same approximation and
// ambiguity (ET2 with ambiguity is EFE2), else a name made of the two.
export function objectiveAgent(objective, caps) {
  if (!objective || typeof objective !== 'object') return 'custom';
  if (typeof objective.agent === 'string') return objective.agent;
  const approx = objective.approximation;
  const amb = objective.ambiguity !== false;
  const match = caps && caps.agents.find((a) => a.objective && a.objective.approximation === approx
    && (a.objective.ambiguity !== false) === amb);
  if (match) return match.name;
  return `${approx}${amb ? '' : ' risk only'}`;
}
