"""Build of the one optional C extension (takeoff.model._muscle_kernel, the one-pose muscle geometry kernel);
everything else is in pyproject.toml. Without a C compiler the build goes on and NumPy stands in for it."""
from setuptools import Extension, setup

setup(ext_modules=[Extension("takeoff.model._muscle_kernel", ["takeoff/model/_muscle_kernel.c"],
                             extra_compile_args=["-O3", "-std=c99"], libraries=["m"],
                             optional=True)])
