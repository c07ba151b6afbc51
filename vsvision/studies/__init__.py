"""Studies: many closed-loop runs (sweeps, Monte Carlo over seeds) on any executor (``runner``:
serial, processes, Dask, and the vectorised ``batch`` path), resumable by each run's
fingerprint; the named studies (``anisotropy``, ``latency``, ``calibration``, ``faults``, with
``named`` their registry and ``common`` their helpers), whose summaries compute every finding
from the rows; and the linear predictions they are compared with (``predict``). Depends on
:mod:`vsvision.servo`; only the commands depend on it."""
