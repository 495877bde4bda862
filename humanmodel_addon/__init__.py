"""HumanModel: a personalised, rigged, textured 3D model from one Kinect-style capture.

Importing this package imports nothing from Blender; ``register()`` brings in the
Blender layer (``humanmodel_addon.blender``) only when Blender asks for it.
"""


def register():
    from .blender import registration

    registration.register()


def unregister():
    from .blender import registration

    registration.unregister()
