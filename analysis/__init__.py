"""Post-processing of fdem_core run files: metrics, breakage, force chains, figures and reports.

Reads the netCDF outputs (and may use ``fdem_core``'s public API); ``fdem_core`` never imports
this package.
"""
