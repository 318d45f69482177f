// efeplan dashboard: six views (Plan, Landscape, Accuracy, Runs, Sweeps,
// Agents) behind keyboard-usable tabs, routed by the URL hash (#plan,
// #landscape, #accuracy, #runs, #runs/<id>, #runs/compare/<id>,<id>...,
// #sweeps, #sweeps/<id>, #agents, #agents/<id>). Every form is built from the server's
// GET /v1/capabilities; <body data-ready> is set once they all are.

import { AccuracyView } from './js/accuracy.js';
import { AgentsView } from './js/agents.js';
import { api } from './js/api.js';
import { LandscapeView } from './js/landscape.js';
import { PlanView } from './js/plan.js';
import { resizeWithin } from './js/plots.js';
import { RunsView } from './js/runs.js';
import { SweepsView } from './js/sweeps.js';

const TABS = ['plan', 'landscape', 'accuracy', 'runs', 'sweeps', 'agents'];

function showGlobalError(message) {
  const el = document.getElementById('global-error');
  el.textContent = message;
  el.hidden = false;
}

// Nothing that goes wrong leaves a blank page: it is said at the top.
window.addEventListener('error', (ev) => showGlobalError(`Something went wrong in the dashboard: ${ev.message}`));
window.addEventListener('unhandledrejection', (ev) => {
  const r = ev.reason;
  showGlobalError(`Something went wrong in the dashboard: ${r && r.message ? r.message : String(r)}`);
});

function parseRoute() {
  const h = decodeURIComponent(window.location.hash.replace(/^#\/?/, ''));
  const [tab, id, rest] = h.split('/');
  if (tab === 'runs' && id === 'compare') return { tab: 'runs', compare: (rest || '').split(',').filter(Boolean) };
  if (tab === 'runs' && id) return { tab: 'runs', runId: id };
  if (tab === 'sweeps' && id) return { tab: 'sweeps', sweepId: id };
  if (tab === 'agents' && id) return { tab: 'agents', agentId: id };
  return { tab: TABS.includes(tab) ? tab : 'plan' };
}

// Routes at once (pushState fires no hashchange); the back button and links
// come through hashchange / popstate.
function navigate(hash) {
  if (window.location.hash !== hash) window.history.pushState(null, '', hash);
  route({ force: true });
}

let views;
let currentTab = null;

function selectTab(tab, { focus = false } = {}) {
  for (const name of TABS) {
    const button = document.getElementById(`tab-${name}`);
    const panel = document.getElementById(`panel-${name}`);
    const on = name === tab;
    button.setAttribute('aria-selected', String(on));
    button.tabIndex = on ? 0 : -1;
    panel.hidden = !on;
    if (on && focus) button.focus();
  }
  if (currentTab && currentTab !== tab && views[currentTab].hide) views[currentTab].hide();
  currentTab = tab;
}

let lastHash = null;

function route({ force = false } = {}) {
  if (!force && window.location.hash === lastHash) return;
  lastHash = window.location.hash;
  const r = parseRoute();
  selectTab(r.tab);
  views[r.tab].show(r);
  // Graphs drawn while their panel was hidden take their size now.
  requestAnimationFrame(() => resizeWithin(document.getElementById(`panel-${r.tab}`)));
}

function setupTabs() {
  const list = document.getElementById('tabs');
  list.addEventListener('click', (ev) => {
    const button = ev.target.closest('[role="tab"]');
    if (!button) return;
    navigate(`#${button.id.replace(/^tab-/, '')}`);
  });
  // Arrow keys, Home and End move between tabs (and select them).
  list.addEventListener('keydown', (ev) => {
    const i = TABS.indexOf(currentTab);
    let j = null;
    if (ev.key === 'ArrowRight') j = (i + 1) % TABS.length;
    else if (ev.key === 'ArrowLeft') j = (i + TABS.length - 1) % TABS.length;
    else if (ev.key === 'Home') j = 0;
    else if (ev.key === 'End') j = TABS.length - 1;
    if (j === null) return;
    ev.preventDefault();
    navigate(`#${TABS[j]}`);
    document.getElementById(`tab-${TABS[j]}`).focus();
  });
}

async function showServerInfo() {
  const el = document.getElementById('server-info');
  try {
    const v = await api('GET', 'v1/version');
    const name = (v && (v.name || v.server)) || 'efeplan';
    const version = v && v.version ? ` ${v.version}` : '';
    el.textContent = `${name}${version}`;
    if (v && v.build_type) el.title = `build: ${v.build_type}`;
  } catch (err) {
    el.textContent = err.status === 0 ? 'server unreachable' : '';
  }
}

function main() {
  const runs = new RunsView({ navigate });
  const sweeps = new SweepsView({ navigate, runs });
  runs.sweeps = sweeps;
  views = {
    plan: new PlanView({ navigate, runs }),
    landscape: new LandscapeView(),
    accuracy: new AccuracyView(),
    runs,
    sweeps,
    agents: new AgentsView({ navigate }),
  };
  Promise.all(Object.values(views).map((v) => v.ready)).then(() => { document.body.dataset.ready = 'true'; });
  setupTabs();
  window.addEventListener('hashchange', () => route());
  window.addEventListener('popstate', () => route());
  route({ force: true });
  showServerInfo();
}

try {
  main();
} catch (err) {
  showGlobalError(`The dashboard could not start: ${err.message}`);
  throw err;
}
