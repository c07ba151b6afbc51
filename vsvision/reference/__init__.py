"""Reference camera motions (the paper's trajectory generation): desired screws T*(t), the desired
pose by exact integration (eq. 6), and (with :mod:`.features`) s*(t) and ds*/dt."""
