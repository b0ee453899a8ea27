"""Build of rocksight's optional compiled kernels (everything else is in pyproject.toml).

``src/rocksight/_kernels/kernels.c`` is plain C (no Python or numpy headers), so a C
compiler alone builds it; rocksight loads it with ctypes. The extension is optional:
without a compiler (or if the build fails for any reason) the install still succeeds and
rocksight uses its numpy / scipy path, which gives the same results, more slowly.
"""

import sys
import zlib
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext


class _OptionalBuildExt(build_ext):
    """build_ext that warns, never fails, when the kernels cannot be compiled or linked."""

    def run(self):
        try:
            super().run()
        except Exception as error:  # noqa: BLE001 - no compiler at all (setuptools raises before compiling)
            print(f"rocksight: compiled kernels not built ({error}); using the numpy path", file=sys.stderr)

    def build_extension(self, ext):
        try:
            super().build_extension(ext)
        except Exception as error:  # noqa: BLE001 - a compile or link error
            print(f"rocksight: compiled kernels not built ({error}); using the numpy path", file=sys.stderr)


_SOURCE = "src/rocksight/_kernels/kernels.c"
# -O3: the same roundings as -O2 (no fast-math: a reduction is never reordered; only independent lanes, such as the
# 10 moment sums of one pair, become vector operations), ~3 % fewer instructions in a whole `rocksight segment`
# (callgrind: the moment sums 220 -> 162 M, nearest labels 195 -> 167 M) and the same labels on 38 cached scenes;
# no fused multiply-add: the kernels round as numpy does (their results are compared bit for bit); -fno-wrapv
# undoes the -fwrapv of CPython's own CFLAGS, which setuptools passes first: with it the radius pairs, k-NN and
# moment sums of a 113k-point cloud took ~15 ms (~13 %) longer (no kernel relies on signed wrap-around: the grid
# keys are checked against overflow, and a UBSan run over the cached scenes was clean)
_FLAGS = [] if sys.platform == "win32" else ["-O3", "-fno-wrapv", "-ffp-contract=off", "-fvisibility=hidden"]
# the source's hash, built in: rocksight does not load a library built from another kernels.c (a stale
# editable build after a pull), it takes the numpy path until `pip install -e .` builds it again
_HASH = f"{zlib.crc32(Path(__file__).resolve().parent.joinpath(_SOURCE).read_bytes()):08x}"

setup(
    ext_modules=[Extension("rocksight._kernels._native", [_SOURCE], extra_compile_args=_FLAGS,
                           define_macros=[("RS_SOURCE_HASH", f'"{_HASH}"')],
                           libraries=[] if sys.platform == "win32" else ["m", "pthread"], optional=True)],
    cmdclass={"build_ext": _OptionalBuildExt},
)
