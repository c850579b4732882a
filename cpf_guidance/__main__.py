import sys

from cpf_guidance.cli import main

sys.exit(main())
