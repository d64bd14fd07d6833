"""Command line ``python -m controllers.ssm.probe`` (console script ``assm-probe``); the code
lives in :mod:`controllers.ssm.probing`."""
import sys

from controllers.ssm.probing import main

if __name__ == "__main__":
    sys.exit(main())
