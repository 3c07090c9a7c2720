import sys

from sirl.cli import main

sys.exit(main())
