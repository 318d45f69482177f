// The paper's experiment (Kouw 2024, Sections 2 and 5, and Figure 2) as the
// dashboard's starting requests.

const eye = (n, s = 1) => Array.from({ length: n }, (_, i) => Array.from({ length: n }, (_, j) => (i === j ? s : 0)));

export const paperModel = () => ({
  dynamics: { preset: 'double_integrator_2d', dt: 0.5, sigma: [0.1, 0.1] },
  sensor: { type: 'range_bearing', station: [0, 0], R: [[1e-6, 0], [0, 1e-6]] },
});

// First planning step of the experiment: belief m0 = x0 = [0, -1, 0, 0],
// S0 = 0.5 I; goal prior at g(x*) with x* = [0, 1, 0, 0], S* = 0.5 I;
// eta = 1e-8; horizon 5; controls in [-1, 1]. Angles are wrapped as the
// API does by default (the form's checkbox unwraps them as the paper does).
export const paperPlanRequest = () => ({
  model: paperModel(),
  belief: { mean: [0, -1, 0, 0], cov: eye(4, 0.5) },
  goal: { state: [0, 1, 0, 0], cov: eye(2, 0.5) },
  objective: { approximation: 'ET2', ambiguity: true, control_precision: 1e-8 },
  horizon: 5,
  control_bounds: { lower: [-1, -1], upper: [1, 1] },
});

// Figure 2: S_t = I over a 100 x 100 grid of positions (bearing differences
// wrapped, the API's default; the paper's plain numbers are one checkbox away).
export const paperLandscapeRequest = () => ({
  model: paperModel(),
  goal: { state: [0, 1, 0, 0], cov: eye(2, 0.5) },
  cov: eye(4, 1),
  x: { min: -1.5, max: 1.5, n: 100 },
  y: { min: -0.8, max: 2.2, n: 100 },
  objectives: ['EFE1', 'EFER', 'EFE2', 'EFEU'],
});

export const paperRunRequest = () => ({
  name: 'paper experiment',
  preset: 'kouw2024',
  agents: ['EFE1', 'EFE2', 'EFER'],
  repetitions: 100,
  seed: 1,
});

export { eye };

// The Accuracy view's start: the paper's sensor, a belief 1 unit from the
// station with S = 0.5 I (where ET1 and the reference visibly disagree).
export const paperMomentsRequest = () => ({
  model: paperModel(),
  belief: { mean: [0, -1, 0, 0], cov: eye(4, 0.5) },
  reference: { samples: 200000, seed: 1 },
});
