"""`python -m console`: the `autolabel` console script."""
import sys

from console import main

sys.exit(main())
