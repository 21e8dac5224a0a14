"""Diagnosis: trace the residual to a named physical effect, fit it, report before/after."""
