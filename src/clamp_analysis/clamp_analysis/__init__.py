"""clamp_analysis: Measurement import, residuals, effect library, fitting and validation."""
