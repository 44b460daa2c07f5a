"""Reading demo pickles without running their code: the standard unpickler calls whatever global a file names
(a "demo" can run `os.system` before any check), so demo files go through an unpickler that admits
only what R3M's demo pickles hold: dicts, lists, tuples, strings, numbers, NumPy arrays, dtypes and
scalars. Anything else is refused, naming the first forbidden global."""
from __future__ import annotations

import io
import pickle

ALLOWED = {
    ("builtins", n) for n in ("dict", "list", "tuple", "set", "frozenset", "int", "float", "complex", "str",
                              "bytes", "bytearray", "bool", "slice")
} | {
    ("collections", "OrderedDict"), ("_codecs", "encode"),            # Python 2-era pickles of bytes
} | {
    (m, n) for m in ("numpy.core.multiarray", "numpy._core.multiarray") for n in ("_reconstruct", "scalar")
} | {
    (m, "_frombuffer") for m in ("numpy.core.numeric", "numpy._core.numeric")   # protocol-5 arrays
} | {("numpy", "ndarray"), ("numpy", "dtype")}


class ForbiddenGlobal(pickle.UnpicklingError):
    """The pickle names a global outside ALLOWED."""


class DemoUnpickler(pickle.Unpickler):
    def find_class(self, module: str, name: str):
        if (module, name) in ALLOWED or (module == "numpy" and name.endswith("DType") and name[0].isupper()):
            return super().find_class(module, name)
        raise ForbiddenGlobal(f"forbidden global {module}.{name}: a demo pickle may hold only dicts, lists, "
                              f"numbers, strings and NumPy arrays (nothing that runs code)")


def safe_load(f: io.BufferedIOBase):
    """Unpickle `f`, refusing every global outside ALLOWED."""
    return DemoUnpickler(f).load()
