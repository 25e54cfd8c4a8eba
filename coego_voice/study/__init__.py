"""The simulated study: trials, conditions, metrics, plots and the `coego sim` command."""
