import sys

from drwlc.cli.parser import main

sys.exit(main())
