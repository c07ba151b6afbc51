"""Calibration from LED images: intrinsics, hand-eye, per-frame pose and depth, perturbed
camera files for studies. Uses OpenCV; never pybullet (the simulated views are made by
:mod:`vsvision.app.calibrate`)."""
