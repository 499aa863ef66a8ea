import sys

from fjrobots.cli import main

sys.exit(main())
