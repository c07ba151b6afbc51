"""Studies: many closed-loop runs (sweeps, Monte Carlo over seeds) on any executor, their
tables, plots and the linear predictions they are compared with. Depends on
:mod:`vsvision.experiment`; nothing below depends on it."""
