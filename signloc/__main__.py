import sys

from signloc.cli import main

sys.exit(main())
