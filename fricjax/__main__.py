import sys

from fricjax.app.cli import main

sys.exit(main())
