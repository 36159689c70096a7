"""Compiler-facing helpers: the fusion hint ``once``, the own ``sincos``, the jit options."""
