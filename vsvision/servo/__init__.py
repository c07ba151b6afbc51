"""The closed loop: an experiment assembled from its file (``setup``), the run's plan (``plan``),
the controller (``controller``), the loop and its log (``loop``, ``log``), the plants it runs on
(``plants``) and the metrics of a run (``metrics``)."""
