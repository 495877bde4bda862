"""Pieces of the Kinect v1 simulator (see ``core/simulator.py`` for the entry points).

``shape``    MakeHuman macro targets (gender, age, muscle, weight, height, proportions) on the template
``kinect``   the Kinect v1 camera pair: Burrus calibration, the template -> camera transform, the misregistration
``truth``    ground-truth geometry from the true alpha: the sub-pixel 0.5 contour, armpits and crotch
"""
