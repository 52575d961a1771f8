"""Control laws: PPF transform, ANFTSMC, the ASMC baseline, outer-to-inner extraction, sign surrogates."""
