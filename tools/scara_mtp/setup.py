"""The cffi extension (scara_mtp/_build.py says where the C library comes from)."""
from setuptools import setup

setup(cffi_modules=["scara_mtp/_build.py:ffibuilder"])
