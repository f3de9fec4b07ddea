"""The one compiled module (workflow/_placing.c: the random source's inner loops); the rest of the
package is described in pyproject.toml."""

from setuptools import Extension, setup

setup(ext_modules=[Extension(
    "workflow._placing", ["workflow/_placing.c"],
    # numpy's arithmetic operation for operation: no fused multiply-add (the same spheres bit for bit)
    extra_compile_args=["-O2", "-ffp-contract=off", "-fno-fast-math"],
)])
