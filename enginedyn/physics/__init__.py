"""Engine physics as pure functions on CasADi SX (or floats); no solver code."""
