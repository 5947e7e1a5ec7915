import sys

from hexotica.app.cli import main

sys.exit(main())
