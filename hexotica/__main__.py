import sys

from hexotica.cli import main

sys.exit(main())
