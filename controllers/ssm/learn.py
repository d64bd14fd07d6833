"""Command line ``python -m controllers.ssm.learn`` (console script ``assm-learn``); the code
lives in :mod:`controllers.ssm.learning`."""
import sys

from controllers.ssm.learning import main

if __name__ == "__main__":
    sys.exit(main())
