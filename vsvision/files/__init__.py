"""File formats, each a schema validated at load with the file and key named in every error:
experiment files (``experiment``), camera files (``camera``), target files (``target``) and
hand-eye files (``handeye``). Depends on the core only."""
