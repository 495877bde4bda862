"""The one domain exception of HumanModel.

Every expected failure (bad input, a mesh that cannot serve as a template, a
capture without a person) raises :class:`HumanModelError` with a message that
says what was wrong and what was expected. The Blender layer turns it into
``report({'ERROR'}, str(err))`` and ``{'CANCELLED'}``.
"""


class HumanModelError(Exception):
    """An expected, user-facing failure of a HumanModel stage."""
