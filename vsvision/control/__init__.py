"""Control: the point interaction matrix the tracking law of eq. 4 and the latency predictors."""
