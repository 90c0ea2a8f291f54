"""``python -m halfcar_gym``: the ``halfcar-gym`` command line."""

from halfcar_gym.cli import script

script()
