"""File formats: the experiment file's schema (``experiment``)."""
