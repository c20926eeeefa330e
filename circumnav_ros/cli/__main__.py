"""Allow ``python -m circumnav_ros.cli``."""
import sys

from circumnav_ros.cli import main

sys.exit(main())
