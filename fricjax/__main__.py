import sys

from fricjax.cli import main

sys.exit(main())
