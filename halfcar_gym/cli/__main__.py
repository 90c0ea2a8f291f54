"""``python -m halfcar_gym.cli``: the same as the ``halfcar-gym`` script."""

from . import script

script()
