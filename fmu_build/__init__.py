"""FMU export of the CasADi models (FMI 2.0 / 3.0, ME and CS) — built in a later step."""
