"""``python -m ham_rc_learner.cli``: the same as ``ham-rc``."""

import sys

from ham_rc_learner.cli import main

sys.exit(main())
