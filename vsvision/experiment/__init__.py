"""Experiments: the experiment-file format, and (from #4) the closed loop, logs and metrics."""
