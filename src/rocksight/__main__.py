"""``python -m rocksight`` is the ``rocksight`` command."""

import sys

from rocksight.cli import main

sys.exit(main())
