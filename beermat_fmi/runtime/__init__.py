"""Running FMUs: simulate (FMPy, CS or ME), sweep (Dask),
instances (opening FMUs), native (the embedded solvers through ctypes), integrate (the disk's
flights in-process) and fmu_files (finding and building the disk FMUs)."""
