"""The Kinect v1 simulator, one module per seam (``core/simulator.py`` is its public face and says what is simulated).

``params``       :class:`SimulatorParams`, the tuning defaults and the evaluation preset
``population``   per-participant seeds, the stratified population, each participant's description
``shape``        MakeHuman macro and measurement targets on the template
``body``         the participant's body at rest: shape, stature, head, local shape, cloth bulges, the armpit fold
``clothes``      per-vertex clothing regions and their unshaded colour
``pose``         the A-pose with small changes, or a cooperative person's angles; the body's turn
``kinect``       the Kinect v1 camera pair: Burrus calibration, placement, the depth→color misregistration
``color``        the supersampled color render over a photograph or a procedural room
``depth``        the depth image over a wall and the floor, and the body mask
``realism``      what makes a capture look like a room seen by a real sensor (the evaluation population)
``tracking``     the noisy skeleton and the face
``truth``        the ground truth record and its geometry from the true alpha: the 0.5 contour, armpits, crotch
``folder``       a simulated capture folder with its ``truth/`` folder, written and read
``participant``  :func:`simulate_participant`, the stages in order
"""
