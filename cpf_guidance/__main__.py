import logging
import os
import sys

from cpf_guidance.cli import main

code = main()
if sys.argv[1:2] in (["vehicle"], ["companion"]):
    # a SITL session's children (4 in a session of 3, stopped together and waited for):
    # their files are closed and written by now; skip the interpreter's teardown (freeing
    # every module and object: a tenth of a second each, more on a loaded machine)
    logging.shutdown()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # its reader is gone, or it was closed
            pass
    os._exit(code)
sys.exit(code)
