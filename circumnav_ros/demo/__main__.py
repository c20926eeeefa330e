"""``python -m circumnav_ros.demo``: the demo's command (``command.main``)."""
import sys

from circumnav_ros.demo.command import main

sys.exit(main())
