from __future__ import annotations

import sys

from stereoviz.cli import main

sys.exit(main())
