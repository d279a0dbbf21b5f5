import sys

from antfleet.cli import main
from antfleet.orphan import guard_parent

guard_parent()
sys.exit(main())
