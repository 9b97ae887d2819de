"""The fits' default choices, in a module without CasADi so that the command line shows them at once."""

#: the full-model coefficients `identify full` fits unless told otherwise
FULL_FIT_COEFFICIENTS = ("c_magnus", "c_drag0", "c_dyn")
#: the full-model coefficients `calibrate` fits unless told otherwise
CALIBRATION_COEFFICIENTS = ("c_magnus", "c_lever", "c_dyn", "c_drag0")
