"""Text summary of a loaded :class:`~planner_core.bundle.Bundle` (``dhc-plan check``)."""
import numpy as np

__all__ = ["summary_text"]


def _fmt(x):
    return f"{x:.4g}" if isinstance(x, float) else str(x)


def summary_text(bundle):
    """Multi-line summary: provenance, parameters, landmarks, local policies, clusters."""
    p = bundle.params
    unit = p["units"]
    lines = [
        f"bundle {bundle.path}",
        f"  format {bundle.format_version}, planner {bundle.planner_version}, "
        f"built {bundle.created_utc}, scenario {bundle.scenario_name!r}",
        f"  units {unit}, dimension {p['dimension']}, rho {_fmt(p['rho'])}, "
        f"gamma {_fmt(p['gamma'])}, VI tolerance {_fmt(p['tolerance'])}",
    ]
    c = p["covariance"]
    lines.append(f"  covariance space: N_L {c['n_l']}, N_A {c['n_a']}, N_T {c['n_t']}, "
                 f"kappa_L {_fmt(c['kappa_l'])}, kappa_A {_fmt(c['kappa_a'])}, "
                 f"lambda_max {_fmt(c['lambda_max'])}"
                 + "".join(f", {k} {c[k]}" for k in ("direction_rule", "rounding", "exact_depth")
                           if k in c))
    s = p["sensor"]
    lines.append(f"  sensor: {s['width']}x{s['height']} px, focal {s['focal_px']:.4g} px, "
                 f"baseline {_fmt(s['baseline'])} {unit}, pixel covariance {s['pixel_cov_name']}")
    t = p["team"]
    lines.append(f"  team: comm range {_fmt(t['comm_range'])}, step {_fmt(t['step_length'])}, "
                 f"{len(t['robots'])} robot(s)"
                 + (": " + ", ".join(r["id"] for r in t["robots"]) if t["robots"] else ""))
    lm = bundle.landmarks
    lines.append(f"landmarks: {len(lm)}")
    for k in range(len(lm)):
        mean = ", ".join(f"{v:.4g}" for v in lm.means[k])
        sd = np.sqrt(np.max(np.linalg.eigvalsh(lm.covariances[k])))
        lines.append(f"  {int(lm.ids[k]):4d} {lm.names[k]!s:24.24} {lm.colors[k]!s:9.9} "
                     f"mean ({mean}) sd<= {sd:.3g}  {lm.templates[k]} -> local {int(lm.local_policy[k])}")
    lines.append(f"local policies: {len(bundle.local_policies)}")
    for pol in bundle.local_policies:
        st = pol.stats
        lines.append(f"  {pol.id:3d} {pol.template} ({pol.kind}): {pol.policy.shape[0]} poses x "
                     f"{pol.policy.shape[1]} covariances, {pol.boundary.size} entries, K <= "
                     f"{pol.k_bound}, N_T {st['n_t']}, lambda_max {st['lambda_max']:.4g}, "
                     f"{st['iterations']} sweeps, residual {st['residual']:.2g}, "
                     f"{st['solve_seconds']:.3g} s")
    sizes = [c.landmark_ids.size for c in bundle.clusters]
    lines.append(f"clusters: {len(bundle.clusters)} (sizes {min(sizes)}..{max(sizes)})")
    for cl in bundle.clusters:
        lengths = cl.lengths
        steps = [len(tr.waypoints) - 1 for tr in cl.trajectories]
        ids = " ".join(str(int(i)) for i in cl.landmark_ids)
        lines.append(f"  cluster {cl.id:3d}: {cl.landmark_ids.size} landmarks [{ids}], "
                     f"{len(cl.entry_points)} entry points, L {lengths.min():.4g}/"
                     f"{lengths.mean():.4g}/{lengths.max():.4g} {unit} (min/mean/max), "
                     f"{min(steps)}..{max(steps)} steps, solved in {cl.solve_seconds:.3g} s")
    tm = bundle.timing
    if tm:
        lines.append("timing: " + ", ".join(f"{k} {_fmt(v)}" for k, v in tm.items()))
    return "\n".join(lines)
