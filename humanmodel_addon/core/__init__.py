"""Pure core of HumanModel: numpy, scipy and OpenCV only; never Blender.

One pixel convention throughout: OpenCV's ``(x, y)``, origin at the top-left,
y down. One 3D convention for templates (metres, Z up, facing -Y, feet on
Z = 0) and the OpenCV camera frame for cameras (x right, y down, z forward).
"""
