"""The README's door to ``ubvms-headroom`` (``ubvms_bench.headroom``): ``python headroom.py --help``.

Imported (``import headroom``, the module's first home), it is ``ubvms_bench.headroom`` itself, with a
DeprecationWarning; import that instead.
"""

import sys
import warnings

from ubvms_bench import headroom as _module

if __name__ == "__main__":
    sys.exit(_module.main())
warnings.warn(
    "import ubvms_bench.headroom: the root headroom.py is the command's door", DeprecationWarning, stacklevel=2
)
sys.modules[__name__] = _module
