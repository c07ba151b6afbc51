"""The commands above the loop: one module per command (``run``, ``reproduce``, ``render``,
``calibrate``, ``bench``) and the outputs they draw (``figures``, ``video``)."""
