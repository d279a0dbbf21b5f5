import sys

try:  # stopped while still starting (a fleet stopped at start-up): an exit code, no traceback
    from antfleet.cli import main
    from antfleet.orphan import guard_parent

    guard_parent()
    code = main()
except KeyboardInterrupt:
    code = 130
sys.exit(code)
