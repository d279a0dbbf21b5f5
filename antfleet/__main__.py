import sys

from antfleet.cli import main

sys.exit(main())
