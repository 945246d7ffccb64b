"""``python -m up_llmflax.cli``: the ``llmflax`` command."""

import sys

from . import main

sys.exit(main())
