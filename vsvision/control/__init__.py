"""Control: the point interaction matrix (``interaction``), the tracking law of eq. 4 with its
weighted pseudo-inverse, feature weights and saturation (``law``), and the latency predictors
(``predict``: a filterpy Kalman filter per point, motion from the commanded screws). Pure
functions on arrays; never imports the plant, the loop or plotting."""
