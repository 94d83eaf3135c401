"""Collocation of implicit dynamics into a Drake MathematicalProgram."""
