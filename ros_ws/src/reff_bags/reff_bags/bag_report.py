"""
Run report: an evaluated run written as ``report.json``, ``report.md`` and PNG figures.

``report.json`` is the :class:`reff_bags.bag_metrics.RunReport` (non-finite floats as
null, ``'inf'`` or ``'-inf'``); ``report.md`` its tables (overall and per episode,
the re-scoring comparison, the damage); the figures are the bands of the cumulative
r_int and of |kappa(t+1) - kappa(t)| over episodes, each episode's R_eff trace and
the trajectories.
"""

from dataclasses import asdict
import json
import math
from pathlib import Path

import numpy as np

from reff_bags.bag_metrics import RunReport
from reff_bags.mcap_scan import plural


def _number(value: object, digits: int = 3) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return '-'
    if isinstance(value, float):
        return f'{value:.{digits}f}'
    return str(value)


def markdown(report: RunReport) -> str:
    """Return the report as a Markdown document."""
    overall = report.overall
    steps = overall['timesteps']
    lines = [
        f'# Evaluation of `{report.bag}`', '',
        f'Source: {report.source}; R_eff, r_int and kappa {report.values} '
        f'(tau {report.settings["tau"]}, alpha {report.settings["alpha"]}, '
        f'beta {report.settings["beta"]}).', '',
        '| episodes (complete) | success % | median timesteps (p25; p75) | goal visible % '
        '| R_eff median | cumulative r_int median | median abs kappa change '
        '| r_int < 0 while closer (Table 4) |',
        '|---|---|---|---|---|---|---|---|',
        f'| {overall["episodes"]} ({overall["complete_episodes"]}) '
        f'| {_number(overall["success_percent"], 1)} '
        f'| {_number(steps["median"], 0)} ({_number(steps["p25"], 0)}; '
        f'{_number(steps["p75"], 0)}) | {_number(overall["goal_visible_percent"], 1)} '
        f'| {_number(overall["r_eff_median"])} | {_number(overall["cumulative_r_int"]["median"])} '
        f'| {_number(overall["kappa_change"]["median"], 4)} '
        f'| {_number(overall["negative_r_int_closer_ratio"], 4)} |', '',
        '| episode | steps | complete | success | return | goal visible % | R_eff median '
        '| cumulative r_int | median abs kappa change | r_int < 0 while closer |',
        '|---|---|---|---|---|---|---|---|---|---|',
    ]
    for e in report.episodes:
        lines.append(f'| {e.episode} | {e.steps} | {e.complete} | {e.success} '
                     f'| {_number(e.return_ext)} | {_number(e.goal_visible_percent, 1)} '
                     f'| {_number(e.r_eff_median)} | {_number(e.cumulative_r_int)} '
                     f'| {_number(e.kappa_change_median, 4)} | {e.negative_r_int_closer} |')
    if report.comparison:
        lines += ['', 'Recomputed against recorded values: ' + ', '.join(
            f'{k} {_number(v, 9) if isinstance(v, float) else v}'
            for k, v in report.comparison.items())]
    if report.damage:
        lines += ['', f'**The bag is damaged**: {report.damage}. Figures cover every intact '
                      f'chunk; skipped: {plural(report.lost_chunks, "chunk")} '
                      f'({plural(report.lost_messages, "message")}).']
    lines += ['', 'Figures: `cumulative_r_int.png`, `kappa_change.png`, `r_eff.png`, '
                  '`trajectories.png`.']
    return '\n'.join(lines) + '\n'


def write_figures(report: RunReport, series: list[dict], output: Path) -> list[Path]:
    """Write the band plots, R_eff traces and trajectories as PNG files."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    written = []
    for key, title, label in (
            ('cumulative_r_int', 'Cumulative r_int over episodes', 'cumulative r_int'),
            ('kappa_change', '|kappa(t+1) - kappa(t)| over episodes', '|delta kappa|')):
        band = report.bands[key]
        figure, axes = plt.subplots(figsize=(6, 3.5))
        t = np.arange(1, len(band['median']) + 1)
        as_array = {k: np.array([np.nan if v is None else v for v in band[k]]) for k in band}
        axes.plot(t, as_array['median'], color='tab:blue', label='median')
        axes.fill_between(t, as_array['p25'], as_array['p75'], color='tab:blue', alpha=0.25,
                          label='25th-75th percentile')
        axes.set(xlabel='timestep', ylabel=label, title=title)
        axes.legend(loc='best')
        figure.tight_layout()
        path = output / f'{key}.png'
        figure.savefig(path, dpi=110)
        plt.close(figure)
        written.append(path)
    figure, axes = plt.subplots(figsize=(6, 3.5))
    for summary, values in zip(report.episodes, series):
        axes.plot(np.where(np.isfinite(values['r_eff']), values['r_eff'], np.nan), lw=0.8,
                  label=f'episode {summary.episode}' if len(series) <= 8 else None)
    axes.set(xlabel='timestep', ylabel='R_eff (agent, goal)', title='Effective resistance')
    if len(series) <= 8 and series:
        axes.legend(loc='best', fontsize=7)
    figure.tight_layout()
    written.append(output / 'r_eff.png')
    figure.savefig(written[-1], dpi=110)
    plt.close(figure)
    figure, axes = plt.subplots(figsize=(5, 5))
    drawn = False
    for summary, values in zip(report.episodes, series):
        if not np.isfinite(values['x']).any():
            continue
        drawn = True
        color = ('tab:green' if summary.success else 'tab:red' if summary.complete
                 else 'tab:gray')
        axes.plot(values['x'], values['y'], color=color, lw=1.0)
        axes.plot(values['x'][0], values['y'][0], 'o', color=color, ms=4)
        axes.plot(values['x'][-1], values['y'][-1], '*' if summary.success else 'x',
                  color=color, ms=8)
    axes.set(xlabel='x [m]', ylabel='y [m]', aspect='equal',
             title='Trajectories (green: goal reached, red: failed, grey: unfinished)' if drawn
             else 'No trajectory recorded')
    figure.tight_layout()
    written.append(output / 'trajectories.png')
    figure.savefig(written[-1], dpi=110)
    plt.close(figure)
    return written


def _json_ready(value: object) -> object:
    if isinstance(value, float) and not math.isfinite(value):
        return None if math.isnan(value) else ('inf' if value > 0 else '-inf')
    if isinstance(value, dict):
        return {k: _json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_ready(v) for v in value]
    return value


def write_report(report: RunReport, series: list[dict], output: Path,
                 figures: bool = True) -> list[Path]:
    """Write report.json, report.md and (optionally) the figures into ``output``."""
    output.mkdir(parents=True, exist_ok=True)
    document = asdict(report)
    (output / 'report.json').write_text(json.dumps(_json_ready(document), indent=1) + '\n')
    (output / 'report.md').write_text(markdown(report))
    written = [output / 'report.json', output / 'report.md']
    if figures:
        written += write_figures(report, series, output)
    return written
