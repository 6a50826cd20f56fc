"""Developers' checks: long functions (function_lengths) and results compared across a change
(compare_results). Run them as modules from the repository root."""
