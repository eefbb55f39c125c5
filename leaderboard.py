"""The README's door to ``ubvms-leaderboard`` (``ubvms_bench.leaderboard``): ``python leaderboard.py --help``.

Imported (``import leaderboard``, the module's first home), it is ``ubvms_bench.leaderboard`` itself, with a
DeprecationWarning; import that instead.
"""

import sys
import warnings

from ubvms_bench import leaderboard as _module

if __name__ == "__main__":
    sys.exit(_module.main())
warnings.warn(
    "import ubvms_bench.leaderboard: the root leaderboard.py is the command's door", DeprecationWarning, stacklevel=2
)
sys.modules[__name__] = _module
