import sys

from rotor_twin.cli import main

sys.exit(main())
