"""The README's door to ``ubvms-train`` (``ubvms_bench.train``): ``python train.py --help``.

Imported (``import train``, the module's first home), it is ``ubvms_bench.train`` itself, with a
DeprecationWarning; import that instead.
"""

import sys
import warnings

from ubvms_bench import train as _module

if __name__ == "__main__":
    sys.exit(_module.main())
warnings.warn("import ubvms_bench.train: the root train.py is the command's door", DeprecationWarning, stacklevel=2)
sys.modules[__name__] = _module
