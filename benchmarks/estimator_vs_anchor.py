"""Our 2-axis scanning estimator beside the anchor, in the anchor's own simulation (issue 15).

Both agent pairs run in ``anchor_reference``'s vectorised driver of the Tan group's model (tan
scenario: y = Ad g(psi_rx) h(psi_tx) e^(-c d) / d^2 + noise, 0.5 s iterations, 300 iterations,
their initial-offset draws, error = net_angle, scan included, mean over the last 20 % and both
robots) on the *same* initial draws and the *same* noise samples. Ours: the scanning EKF
(``estimation.field_ekf``) + a P controller (``control.scanning_agent``), both robots
scanning on orthogonal circles and exchanging [scan, step] over the link. Printed and plotted:
net and scan-centre error of both, our scan-centre RMS beside the posterior CRLB (static, own
signal, ``estimation.pcrb``), NIS in its two-sided 95 % band, gated samples, divergences
(error > 20 deg throughout the last 20 %), and the issue's targets with verdicts.

Usage: ``python benchmarks/estimator_vs_anchor.py [--runs 1000] [--quick]
[--variant default|rate|no-messages|ukf]``
"""

from __future__ import annotations

import argparse
import json
import math
import os
from pathlib import Path
import sys

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from anchor_reference import (  # noqa: E402  (the driver lives beside this script)
    ROOT,
    anchor_pair,
    ours_pair,
    save_figure,
    sweep,
)

from uwoc_ros.core.control.scanning_agent import (  # noqa: E402
    ScanningAgent,
    ScanningAgentConfig,
)
from uwoc_ros.core.estimation.field_ekf import ScanningEkfConfig  # noqa: E402

#: Issue 15 targets.
NET_LIMIT_NEAR_DEG = 0.5          # up to NEAR_LIMIT_M
NEAR_LIMIT_M = 2.3
NET_LIMIT_ALL_DEG = 1.0           # every distance to 5.06 m
CRLB_RATIO_LIMIT = 1.5            # scan-centre RMS / PCRB at 2.3 m
NIS_RUN_FRACTION = 0.90


def rate_pair() -> tuple[ScanningAgent, ScanningAgent]:
    """Ours with the LOS rate really estimated (prior 0.05 deg/s) and the decoupled prediction."""
    ekf = ScanningEkfConfig(initial_rate_std_rad_s=math.radians(0.05),
                            couple_gain_to_angles=False)
    return tuple(ScanningAgent(ScanningAgentConfig(scan_slot=slot, ekf=ekf)) for slot in (0, 1))


def ukf_pair() -> tuple[ScanningAgent, ScanningAgent]:
    """Ours with the unscented (UKF) prediction."""
    ekf = ScanningEkfConfig(prediction='unscented')
    return tuple(ScanningAgent(ScanningAgentConfig(scan_slot=slot, ekf=ekf)) for slot in (0, 1))


#: --variant: (our agent pair, whether the link delivers messages).
VARIANTS = {'default': (ours_pair, True), 'rate': (rate_pair, True),
            'no-messages': (ours_pair, False), 'ukf': (ukf_pair, True)}


def evaluate(runs: int, seed: int, progress: bool, variant: str = 'default') -> dict:
    """Distance sweep of the anchor and ours on the same draws and noise; per-distance figures."""
    rng = np.random.default_rng(seed)
    scales = np.round(0.2 * np.arange(2, 12), 10)
    theta = rng.uniform(0.0, 360.0, size=(2, runs))       # the same draw as anchor_reference
    factory, deliver = VARIANTS[variant]
    pairs = (('anchor EKF', anchor_pair, 0), ('ours', factory, 0))
    res = sweep('distance', scales, runs, theta, 300, 10.0, 'published', seed, progress, pairs,
                deliver_messages=deliver)
    n = len(scales)

    def per_point(values: np.ndarray) -> np.ndarray:
        return values.reshape(*values.shape[:-1], n, -1)

    anchor, ours = res['anchor EKF'], res['ours']
    est = ours.estimator
    rows = []
    for j, scale in enumerate(scales):
        a_net = per_point(anchor.net_angle_deg)[j]
        o_net = per_point(ours.net_angle_deg)[j]
        o_rms = np.sqrt((per_point(ours.centre_rms_deg)[:, j] ** 2).mean())
        a_rms = np.sqrt((per_point(anchor.centre_rms_deg)[:, j] ** 2).mean())
        bound = np.degrees(np.sqrt((per_point(est['bound_rms_rad'])[:, j] ** 2).mean()))
        joint = np.degrees(np.sqrt((per_point(est['joint_bound_rms_rad'])[:, j] ** 2).mean()))
        in_band = per_point(est['nis_in_band'])[:, j]
        rows.append({
            'distance_m': round(2.3 * scale, 2),
            'anchor_net_deg': float(a_net.mean()),
            'anchor_net_se_deg': float(a_net.std(ddof=1) / math.sqrt(a_net.size)),
            'ours_net_deg': float(o_net.mean()),
            'ours_net_se_deg': float(o_net.std(ddof=1) / math.sqrt(o_net.size)),
            'ours_net_p95_deg': float(np.percentile(o_net, 95)),
            'anchor_centre_deg': float(per_point(anchor.centre_error_deg)[j].mean()),
            'ours_centre_deg': float(per_point(ours.centre_error_deg)[j].mean()),
            'anchor_centre_rms_deg': float(a_rms),
            'ours_centre_rms_deg': float(o_rms),
            'pcrb_own_rms_deg': float(bound),
            'pcrb_rms_deg': float(joint),
            'crlb_ratio': float(o_rms / joint),
            'crlb_own_ratio': float(o_rms / bound),
            'nis_mean': float(np.mean(per_point(est['mean_nis'])[:, j])),
            'nis_in_band_fraction': float(in_band.mean()),
            'gated_per_robot_run': float(per_point(est['gated'])[:, j].mean()),
            'searches': int(per_point(est['searches'])[:, j].sum()),
            'radius_final_deg': float(np.degrees(per_point(est['radius_rad'])[:, j].mean())),
            'observability_median': float(np.median(per_point(est['observability'])[:, j])),
            'anchor_divergences': int(per_point(anchor.diverged)[j].sum()),
            'ours_divergences': int(per_point(ours.diverged)[j].sum()),
        })
    return {'runs': runs, 'seed': seed, 'variant': variant, 'rows': rows,
            'anchor_robot_steps_per_s': anchor.robot_steps / anchor.agent_time_s,
            'ours_robot_steps_per_s': ours.robot_steps / ours.agent_time_s}


def targets(data: dict) -> list[tuple[str, bool, str]]:
    """The issue's targets on this run: (target, met, figures)."""
    rows = data['rows']
    near = [r for r in rows if r['distance_m'] <= NEAR_LIMIT_M + 1e-9]
    at_23 = next(r for r in rows if abs(r['distance_m'] - 2.3) < 1e-9)
    worst_near = max(r['ours_net_deg'] for r in near)
    worst_all = max(r['ours_net_deg'] for r in rows)
    centre_worse = [r['distance_m'] for r in rows if r['ours_centre_deg'] > r['anchor_centre_deg']]
    nis_low = min(r['nis_in_band_fraction'] for r in rows)
    divergences = sum(r['ours_divergences'] for r in rows)
    return [
        (f'static mean error <= {NET_LIMIT_NEAR_DEG} deg up to {NEAR_LIMIT_M} m',
         worst_near <= NET_LIMIT_NEAR_DEG, f'worst {worst_near:.3f} deg'),
        (f'<= {NET_LIMIT_ALL_DEG} deg at every distance', worst_all <= NET_LIMIT_ALL_DEG,
         f'worst {worst_all:.3f} deg'),
        ("scan-centre error no worse than the anchor's, every distance", not centre_worse,
         'worse at ' + (', '.join(f'{d:.2f} m' for d in centre_worse) or 'none')),
        (f'scan-centre RMS <= {CRLB_RATIO_LIMIT} x PCRB at 2.3 m',
         at_23['crlb_ratio'] <= CRLB_RATIO_LIMIT, f"ratio {at_23['crlb_ratio']:.2f}"),
        (f'NIS in its 95 % band in >= {NIS_RUN_FRACTION:.0%} of runs',
         nis_low >= NIS_RUN_FRACTION, f'lowest {nis_low:.1%} of runs'),
        ('0 divergences', divergences == 0, f'{divergences} of {len(rows) * data["runs"]}'),
    ]


def markdown(data: dict, load: tuple) -> str:
    """The tables."""
    lines = [f'# Our scanning estimator beside the anchor, in their simulation ({data["runs"]} '
             f'runs per distance, their draws, same noise; variant {data["variant"]})', '',
             'Error = net_angle (scan included), mean over the last 20 % of 300 iterations and '
             'both robots, degrees (+- standard error). Centre = the error of the scan centre; '
             'PCRB = posterior Cramer-Rao bound on the 2-D RMS error of the own LOS estimate '
             "(static, the scan flown) from both robots' samples (ours fuses the other's); "
             'own = from the own signal alone.', '',
             '| d (m) | anchor | ours | ours p95 | anchor centre | ours centre | ours centre '
             'RMS | PCRB RMS | ratio | PCRB own | NIS mean | NIS in band | gated / run | div. '
             'anchor / ours |', '|' + '---|' * 14]
    for r in data['rows']:
        lines.append(
            f"| {r['distance_m']:.2f} | {r['anchor_net_deg']:.3f} +- {r['anchor_net_se_deg']:.3f}"
            f" | {r['ours_net_deg']:.3f} +- {r['ours_net_se_deg']:.3f} | "
            f"{r['ours_net_p95_deg']:.3f} | {r['anchor_centre_deg']:.3f} | "
            f"{r['ours_centre_deg']:.3f} | {r['ours_centre_rms_deg']:.4f} | "
            f"{r['pcrb_rms_deg']:.4f} | {r['crlb_ratio']:.2f} | {r['pcrb_own_rms_deg']:.4f} | "
            f"{r['nis_mean']:.2f} | "
            f"{r['nis_in_band_fraction']:.1%} | {r['gated_per_robot_run']:.2f} | "
            f"{r['anchor_divergences']} / {r['ours_divergences']} |")
    lines += ['', '| target (issue 15) | met | figures |', '|---|---|---|']
    for name, met, figures in targets(data):
        lines.append(f'| {name} | {"yes" if met else "NO"} | {figures} |')
    lines += ['', f"Throughput (agents alone): anchor {data['anchor_robot_steps_per_s']:,.0f}, "
              f"ours {data['ours_robot_steps_per_s']:,.0f} robot-steps/s; load average "
              f'{load[0]:.2f} -> {load[1]:.2f} ({os.cpu_count()} CPUs).', '']
    return '\n'.join(lines)


def plot(data: dict, paths: list[Path]) -> None:
    """Net and centre error of both, and ours against the PCRB."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    d = [r['distance_m'] for r in data['rows']]

    def col(key: str) -> list[float]:
        return [r[key] for r in data['rows']]

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
    ax = axes[0]
    ax.semilogy(d, col('anchor_net_deg'), 'ko-', label='anchor (re-implemented)')
    ax.semilogy(d, col('ours_net_deg'), 's-', color='C0', label='ours')
    ax.semilogy(d, col('anchor_centre_deg'), 'kv:', label='anchor, scan centre')
    ax.semilogy(d, col('ours_centre_deg'), 'v:', color='C0', label='ours, scan centre')
    ax.axhline(NET_LIMIT_ALL_DEG, color='C3', lw=0.8, ls='--', label='targets 1.0 / 0.5 deg')
    ax.plot([d[0], NEAR_LIMIT_M], [NET_LIMIT_NEAR_DEG] * 2, color='C3', lw=0.8, ls='--')
    ax.set_xlabel('distance (m)')
    ax.set_ylabel('mean error, last 20 % (deg)')
    ax.set_title('static, their model and draws, same noise')
    ax.legend(fontsize=8)
    ax = axes[1]
    ax.semilogy(d, col('ours_centre_rms_deg'), 's-', color='C0', label='ours: scan-centre RMS')
    ax.semilogy(d, col('pcrb_rms_deg'), 'k--', label='posterior CRLB (both signals)')
    ax.semilogy(d, col('pcrb_own_rms_deg'), 'k:', label='posterior CRLB (own signal only)')
    ax.semilogy(d, np.multiply(col('pcrb_rms_deg'), CRLB_RATIO_LIMIT), ':', color='C3',
                label=f'{CRLB_RATIO_LIMIT} x CRLB')
    ax.set_xlabel('distance (m)')
    ax.set_ylabel('RMS, last 20 % (deg)')
    ax.set_title('ours against the limit')
    ax.legend(fontsize=8)
    fig.suptitle(f"Scanning estimator vs the anchor ({data['runs']} runs per distance, "
                 f"variant {data['variant']})")
    save_figure(fig, paths)


def main(argv: list[str] | None = None) -> int:
    """Run, print, write JSON, Markdown and PNG; exit 1 if a target is missed."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--runs', type=int, default=1000, help='runs per distance (theirs 1000)')
    parser.add_argument('--seed', type=int, default=2021)
    parser.add_argument('--quick', action='store_true', help='100 runs per distance')
    parser.add_argument('--variant', choices=sorted(VARIANTS), default='default',
                        help='ours as tuned for the static tan model, with the LOS rate '
                        'estimated, with every link message lost, or with the UKF prediction')
    parser.add_argument('--out', default=str(ROOT / 'benchmarks' / 'results'))
    parser.add_argument('--figure', help='also write the PNG here (e.g. docs/figures/...)')
    parser.add_argument('--no-progress', action='store_true')
    args = parser.parse_args(argv)
    if args.quick:
        args.runs = 100
    if args.runs < 2:
        parser.error('--runs must be >= 2')
    before = os.getloadavg()
    data = evaluate(args.runs, args.seed, not args.no_progress, args.variant)
    load = (before[0], os.getloadavg()[0])
    data['load'] = load
    text = markdown(data, load)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    stem = 'estimator_vs_anchor' + ('' if args.variant == 'default' else f'_{args.variant}')
    (out / f'{stem}.json').write_text(json.dumps(data, indent=1))
    (out / f'{stem}.md').write_text(text)
    print(text)
    figures = [out / f'{stem}.png'] + ([Path(args.figure)] if args.figure else [])
    plot(data, figures)
    for path in figures:
        print(f'wrote {path}', file=sys.stderr)
    return 0 if all(met for _, met, _ in targets(data)) else 1


if __name__ == '__main__':
    sys.exit(main())
