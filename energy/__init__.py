"""hltp_energy: operation counts and energy estimates of any torch model (HLTP++'s included).

Installed with the ``hltp`` distribution and imported as ``hltp_energy``. It imports
nothing of the application; timing an exported graph lives with the exporter
(:mod:`hltp_export.latency`).
"""
