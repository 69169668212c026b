"""The paper's experiments (Liu et al., Machines 2026, 14, 495, section 5) through the bench.

- :mod:`experiments`   the four experiments, their variants and the paper's published numbers;
- :mod:`seeds`         the per-seed sensor noise and motor parameter spread (stated in one place);
- :mod:`runs`          one bench run per (case, seed), in parallel processes, with its metrics;
- :mod:`tables`        Tables 2-5 in the paper's layout, "ours (paper)", ours = mean +- std over seeds;
- :mod:`claims`        the paper's percentage claims recomputed from our numbers, with verdicts;
- :mod:`figures`       Figures 6-9 in the paper's style (matplotlib, imported lazily);
- :mod:`report`        the one report.md;
- :mod:`tuning`        `sbw-hil tune --open-loop`: SADE vs scipy DE on the reduced STSMC gain objective.
- :mod:`closed_loop_tuning` `sbw-hil tune`: the same tuners on closed-loop fault runs of the offline bench.
"""
