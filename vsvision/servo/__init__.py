"""The closed loop: an experiment assembled from its file (``setup``), the measurement-
independent plan of a run (``plan``), the controller that turns a field's points into a screw
(``controller``), the loop and its log (``loop``, ``log``), the plants it runs on (``plants``),
the metrics and divergence tests of a run (``metrics``) and the step-by-step API for a loop of
one's own (``api``)."""
