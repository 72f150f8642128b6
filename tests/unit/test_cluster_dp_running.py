"""planner_core.cluster_dp with the running objective, and planner_core.cluster_revisits."""
from types import SimpleNamespace

import numpy as np
import pytest

from planner_core import cluster_dp
from planner_core.cluster_dp import ClusterDP, build_cluster_model
from planner_core.cluster_revisits import RelaxedClusterDP, revisit_gap
from planner_core.errors import PlannerConfigError
from test_cluster_dp import FakeLocalSolution, make_cluster


def running(sols, seed=0):
    """Turn fake local solutions into running-objective ones (negative rewards, traces)."""
    rng = np.random.default_rng(seed)
    out = []
    for s in sols:
        n_cov = s.next_cov.shape[0]
        traces = np.concatenate([[0.0], np.sort(rng.uniform(0.05, 1.0, n_cov - 1))])
        r = SimpleNamespace(**vars(s))
        fake = object.__new__(FakeLocalSolution)
        fake.__dict__.update(vars(r))
        fake.objective = "running"
        fake.cov_space = SimpleNamespace(traces=traces)
        base_rollout = FakeLocalSolution.rollout

        def rollout(w0, c0=None, max_steps=None, _f=fake, _b=base_rollout):
            ro = _b(_f, w0, c0, max_steps)
            cost = (1 - _f.rho) * np.sqrt(_f.cov_space.traces[ro.covs[1:]])
            travel = np.linalg.norm(np.diff(ro.positions, axis=0), axis=1)
            return SimpleNamespace(**{**vars(ro), "rewards": -cost - _f.rho * travel})
        fake.rollout = rollout
        out.append(fake)
    return out


def brute_force_running(sols, rho, gamma, i0, w0):
    """Best value over all orders / leave points with the running costs, by enumeration."""
    m = len(sols)
    best = [-np.inf]
    union = np.concatenate([s.pose_space.positions for s in sols])
    tie_tol = cluster_dp.TIE_RTOL * (1.0 + np.max(np.ptp(union, axis=0)))
    c0 = [(1 - rho) * np.sqrt(s.cov_space.traces[s.prior_index]) for s in sols]

    def go(i, w, remaining, disc, acc):
        r = sols[i].rollout(w, sols[i].prior_index, sols[i].k_bound)
        cost = (1 - rho) * np.sqrt(sols[i].cov_space.traces[r.covs])
        pos = sols[i].pose_space.positions
        wait = sum(c0[l] for l in remaining)            # landmarks still to be sensed
        gained = acc
        for leave in range(r.k + 1):
            if leave > 0:
                gained += disc * gamma ** (leave - 1) * (r.rewards[leave - 1] - wait)
            here = pos[r.poses[leave]]
            if leave == r.k:                            # stop: pay what is left forever
                best[0] = max(best[0], gained - disc * gamma ** leave
                              * (wait + cost[leave]) / (1 - gamma))
            for nxt in sorted(remaining):
                bnd = sols[nxt].pose_space.boundary
                d = np.linalg.norm(sols[nxt].pose_space.positions[bnd] - here, axis=1)
                jn = int(np.flatnonzero(d <= d.min() + tie_tol)[0])
                step = -rho * d[jn] - wait - cost[leave] / (1 - gamma)
                go(nxt, int(bnd[jn]), remaining - {nxt}, disc * gamma ** (leave + 1),
                   gained + disc * gamma ** leave * step)

    go(i0, w0, set(range(m)) - {i0}, 1.0, 0.0)
    return best[0]


@pytest.mark.parametrize("m, seed", [(1, 0), (2, 1), (3, 2), (4, 3)])
def test_running_cluster_dp_equals_brute_force(m, seed):
    rho, gamma = 0.2, 0.9
    sols = running(make_cluster(m, dim=2, seed=seed, rho=rho, gamma=gamma), seed)
    model = build_cluster_model(sols, rho, gamma)
    assert model.running and np.all(model.prior_cost > 0)
    dp = ClusterDP(model)
    rng = np.random.default_rng(seed)
    for _ in range(3):
        i = int(rng.integers(m))
        j = int(rng.integers(sols[i].pose_space.boundary.size))
        w = int(sols[i].pose_space.boundary[j])
        want = brute_force_running(sols, rho, gamma, i, w)
        assert dp.value((1 << m) - 1, i, j) == pytest.approx(want, rel=1e-9, abs=1e-9)
        tr = dp.trajectory(i, j)
        # the executed steps are worth at least the value (the perpetuity at the end is <= 0)
        disc = np.sum(tr.rewards * gamma ** np.arange(tr.rewards.size))
        assert disc >= tr.value - 1e-9 and tr.value == pytest.approx(want, rel=1e-9, abs=1e-9)


def test_paper_objective_tables_have_no_running_terms():
    sols = make_cluster(3, seed=4)
    model = build_cluster_model(sols, 0.2, 0.9)
    assert not model.running and np.all(model.prior_cost == 0)
    assert all(np.all(l == 0) for l in model.leave)
    with pytest.raises(PlannerConfigError, match="objective"):
        build_cluster_model(sols[:2] + running(sols[2:]), 0.2, 0.9)


@pytest.mark.parametrize("m, seed", [(1, 0), (3, 5), (4, 6)])
def test_relaxed_cluster_dp_bounds_ours_from_above(m, seed):
    sols = make_cluster(m, seed=seed)
    gap = revisit_gap(sols, 0.2, 0.9)
    assert np.all(gap.relaxed >= gap.ours - 1e-12) and gap.max_gap >= 0
    if m == 1:
        assert gap.max_gap == 0.0                        # nothing to switch to


def test_relaxed_dp_can_use_a_farther_better_entry():
    """Two landmarks: the relaxed DP may enter the second one at a farther but better entry."""
    rng = np.random.default_rng(0)
    a = FakeLocalSolution(np.array([[0.0, 0.0], [1.0, 0.0]]), np.array([0, 1]), rng, 0.01, 0.9)
    b = FakeLocalSolution(np.array([[3.0, 0.0], [4.0, 0.0]]), np.array([0, 1]), rng, 0.01, 0.9)
    # entering b at its far pose (index 1) is worth much more than at the near one
    b.info_reward[:] = 0.0
    b.info_reward[2:, 1] = 5.0
    b.policy[:, 2:] = 0
    b.policy[1, 2:] = 1
    model = build_cluster_model([a, b], 0.01, 0.9)
    ours, relaxed = ClusterDP(model), RelaxedClusterDP(model)
    assert relaxed.entry_values[3, 0, 0] > ours.entry_values[3, 0, 0]
    with pytest.raises(PlannerConfigError, match="paper"):
        RelaxedClusterDP(build_cluster_model(running([a, b]), 0.01, 0.9))
