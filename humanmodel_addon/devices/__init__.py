"""Live frame sources (Kinect v1/v2, Azure Kinect, simulated, replay); all optional imports."""
