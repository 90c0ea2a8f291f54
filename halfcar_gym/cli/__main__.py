"""``python -m halfcar_gym.cli``: the same as the ``halfcar-gym`` script."""

import sys

from . import main

sys.exit(main())
