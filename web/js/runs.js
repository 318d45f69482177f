// The Runs view: closed-loop Monte Carlo experiments stored by the server.
// The list page (run-list.js: stored runs, the form that starts one, its
// progress) and the run page (run-detail.js: summary, Figure 3, playback,
// downloads, deletion), routed by #runs and #runs/<id>. The figures are in
// run-figures.js, the downloads in run-export.js, the readers of the API's
// answers in run-data.js.

import { describeError } from './api.js';
import { loadCapabilities } from './capabilities.js';
import { resizeWithin } from './plots.js';
import { paperRunRequest } from './presets.js';
import { RunDetail } from './run-detail.js';
import { RunCompare } from './run-compare.js';
import { RunList } from './run-list.js';
import { runName, shortId } from './run-data.js';

export { METRICS, summaryEntries, runAgents } from './run-data.js';

export class RunsView {
  constructor({ navigate }) {
    this.navigate = navigate;
    this.listView = document.getElementById('runs-list-view');
    this.detailView = document.getElementById('run-detail-view');
    this.compareView = document.getElementById('run-compare-view');
    this.pendingRoute = null;
    this.ready = loadCapabilities().then((caps) => {
      this.list = new RunList({ caps, initial: paperRunRequest() });
      this.detail = new RunDetail({ caps, navigate, list: this.list });
      this.compare = new RunCompare({ caps });
      document.getElementById('runs-compare').addEventListener('click', () => this.navigate(this.list.compareHash()));
      // Into the Sweeps view with a base set-up: the form's, or the open run's config.
      document.getElementById('run-to-sweep').addEventListener('click', () => {
        if (this.sweeps) this.sweeps.baseChoice = 'form';
        this.navigate('#sweeps');
      });
      document.getElementById('run-sweep').addEventListener('click', () => {
        const run = this.detail.current && this.detail.current.run;
        if (!run || !this.sweeps) return;
        this.sweeps.useBase(run.config, `this run: ${runName(run)} (${shortId(run.id)})`);
        this.navigate('#sweeps');
      });
      if (this.pendingRoute) this.show(this.pendingRoute);
    }).catch((err) => {
      document.getElementById('run-status').textContent = `Could not load the server's capabilities: ${describeError(err)}`;
      throw err;
    });
  }

  // A request made elsewhere (the Plan view's "Run this set-up").
  useRequest(request) {
    this.list.form.set(request);
    document.getElementById('run-status').textContent = 'The Plan view\'s set-up is in the form: check the repetitions and press Start run.';
  }

  show(route) {
    if (!this.list) { this.pendingRoute = route || {}; return; }
    this.list.active = true;
    if (route && route.compare) {
      this.list.stop();
      this.detail.close();
      this.listView.hidden = true;
      this.detailView.hidden = true;
      this.compareView.hidden = false;
      this.compare.open(route.compare);
    } else if (route && route.runId) {
      this.list.stop();
      this.listView.hidden = true;
      this.compareView.hidden = true;
      this.detailView.hidden = false;
      this.detail.open(route.runId);
    } else {
      this.detail.close();
      this.detailView.hidden = true;
      this.compareView.hidden = true;
      this.listView.hidden = false;
      this.list.load();
      resizeWithin(this.listView);
    }
  }

  hide() {
    if (!this.list) return;
    this.list.active = false;
    this.list.stop();
  }
}
