"""The static results site (``gdbench report site``): leaderboards per benchmark, run pages with the task x
trial grid, one page per episode (video, actions, subgoals, error, seed, init state), paired comparisons,
robustness and ablation pages. Jinja2 templates and a little plain JS; every link relative, nothing fetched
from a network. :func:`gdbench.report.site.build.build_site` builds it."""
