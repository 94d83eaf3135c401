"""Force elements, implicit dynamics residual and Drake system wrappers of the runMaD model."""
