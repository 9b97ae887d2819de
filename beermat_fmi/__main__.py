import sys

from beermat_fmi.cli import main

sys.exit(main())
