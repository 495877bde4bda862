# SPDX-License-Identifier: GPL-3.0-or-later
"""Extension entry point: Blender loads the folder holding blender_manifest.toml."""


def register():
    from .humanmodel_addon import register as _register

    _register()


def unregister():
    from .humanmodel_addon import unregister as _unregister

    _unregister()
