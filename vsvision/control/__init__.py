"""Control: the point interaction matrix and (from #4) the tracking law of eq. 4."""
