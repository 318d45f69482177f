"""Request bodies shared by the Python client's tests: the paper's first
planning step (README, "Calling the API") and a linear model whose filter
step has a closed form."""

import copy

PAPER_MODEL = {
    "dynamics": {"preset": "double_integrator_2d", "dt": 0.5, "sigma": [0.1, 0.1]},
    "sensor": {"type": "range_bearing", "station": [0, 0], "R": [[1e-6, 0], [0, 1e-6]]},
}
PAPER_BELIEF = {"mean": [0, -1, 0, 0],
                "cov": [[0.5, 0, 0, 0], [0, 0.5, 0, 0], [0, 0, 0.5, 0], [0, 0, 0, 0.5]]}
PAPER_GOAL = {"state": [0, 1, 0, 0], "cov": [[0.5, 0], [0, 0.5]]}


def paper_plan():
    return copy.deepcopy({
        "model": PAPER_MODEL, "belief": PAPER_BELIEF, "goal": PAPER_GOAL,
        "objective": {"agent": "EFE2", "wrap_angles": False}, "horizon": 5,
        "control_bounds": {"lower": [-1, -1], "upper": [1, 1]},
        "solver": {"algorithm": "LD_LBFGS"},
    })


# x_k = A x_{k-1} + B u_k + e, e ~ N(0, Q); y = [x1, x2] + v, v ~ N(0, R).
DT = 0.5
LINEAR_A = [[1, 0, DT, 0], [0, 1, 0, DT], [0, 0, 1, 0], [0, 0, 0, 1]]
LINEAR_B = [[0.125, 0], [0, 0.125], [DT, 0], [0, DT]]
LINEAR_Q = [[0.01, 0, 0, 0], [0, 0.02, 0, 0], [0, 0, 0.03, 0], [0, 0, 0, 0.04]]
LINEAR_R = [[0.2, 0.05], [0.05, 0.1]]
LINEAR_MODEL = {"dynamics": {"A": LINEAR_A, "B": LINEAR_B, "Q": LINEAR_Q},
                "sensor": {"type": "position", "R": LINEAR_R}}
LINEAR_BELIEF = {"mean": [0.3, -1.0, 0.2, 0.1],
                 "cov": [[0.5, 0.1, 0, 0], [0.1, 0.4, 0, 0], [0, 0, 0.3, 0.05],
                         [0, 0, 0.05, 0.2]]}


def small_run(name="py-client run", repetitions=3, steps=4, agents=("EFE1", "EFE2")):
    """The paper's experiment, cut down to a few trials of a few steps."""
    return {"name": name, "preset": "kouw2024", "agents": list(agents),
            "repetitions": repetitions, "seed": 7, "scenario": {"steps": steps}}


# ------------------------------------------------------------ linear algebra

def matmul(a, b):
    return [[sum(a[i][k] * b[k][j] for k in range(len(b))) for j in range(len(b[0]))]
            for i in range(len(a))]


def transpose(a):
    return [list(r) for r in zip(*a)]


def kalman_step(mean, cov, u, y):
    """One Kalman filter step of the linear model above, in plain Python:
    the predicted and the posterior Gaussian (closed form)."""
    m = [sum(LINEAR_A[i][k] * mean[k] for k in range(4)) +
         sum(LINEAR_B[i][k] * u[k] for k in range(2)) for i in range(4)]
    p = matmul(matmul(LINEAR_A, cov), transpose(LINEAR_A))
    p = [[p[i][j] + LINEAR_Q[i][j] for j in range(4)] for i in range(4)]
    s = [[p[i][j] + LINEAR_R[i][j] for j in range(2)] for i in range(2)]
    det = s[0][0] * s[1][1] - s[0][1] * s[1][0]
    s_inv = [[s[1][1] / det, -s[0][1] / det], [-s[1][0] / det, s[0][0] / det]]
    k = matmul([row[:2] for row in p], s_inv)  # P H^T S^-1, H = [I 0]
    innovation = [y[0] - m[0], y[1] - m[1]]
    post_mean = [m[i] + k[i][0] * innovation[0] + k[i][1] * innovation[1] for i in range(4)]
    kh_p = matmul(k, p[:2])
    post_cov = [[p[i][j] - kh_p[i][j] for j in range(4)] for i in range(4)]
    return (m, p), (post_mean, post_cov), innovation
