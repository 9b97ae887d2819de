"""Fitting models to data: flightdata (reading flights), identify (closed forms, lambda), shooting
(multiple shooting by CasADi + IPOPT), trajectory_fit and full_fit (the disk models' ODEs),
profiles (profile likelihoods), calibrate, flight_tables and full_predict (the full model
against per-flight tables), predict (tau_max) and synthetic (flights with known constants)."""
